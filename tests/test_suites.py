"""The disturbance and tracking suites: their metrics on signals with known answers, and what
they show about the controllers (checked against analytic answers where there is one)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import make_baseline
from halfquad_gym.benchmark import run_suite
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.metrics import rejection_metrics, tracking_metrics
from halfquad_gym.params import get_profile
from halfquad_gym.suites import DISTURBANCE_ONSET, SUITES, TRACKING_FROM, disturbance_tests, tracking_tests

DT = 0.02


def test_the_lag_of_a_shifted_copy_is_the_shift():
    t = np.arange(0, 20, DT)
    r = np.radians(20) * np.sin(2 * np.pi * 0.2 * t)
    for shift in (0.0, 0.13, 0.5):
        y = np.radians(20) * np.sin(2 * np.pi * 0.2 * (t - shift))
        assert tracking_metrics(t, y, r).lag_s == pytest.approx(shift, abs=DT / 10 + 1e-12)


def test_the_lag_of_a_ramp_is_its_steady_error_over_its_rate():
    t = np.arange(0, 20, DT)
    rate, error = math.radians(20), math.radians(3)
    m = tracking_metrics(t, rate * t - error, rate * t)
    assert m.lag_s == pytest.approx(error / rate, abs=DT / 10)
    assert m.rms_error_deg == pytest.approx(3.0, rel=1e-9)


def test_recovery_is_timed_to_the_last_exit_from_the_band():
    t = np.arange(0, 10, DT)
    y = np.zeros_like(t)
    y[(t >= 1) & (t < 2.5)] = math.radians(3)  # out of the 2 deg band from 1 s to 2.5 s
    m = rejection_metrics(t, y, 0.0, recover_from=1.0, deviation_bound_deg=5.0)
    assert m.recovery_time_s == pytest.approx(1.5) and m.max_deviation_deg == pytest.approx(3.0)
    assert m.passed
    y[-1] = math.radians(3)  # out again at the end: never recovered
    assert rejection_metrics(t, y, 0.0, recover_from=1.0, deviation_bound_deg=5.0).recovery_time_s == math.inf
    assert not rejection_metrics(t, y * 2, 0.0, recover_from=1.0, deviation_bound_deg=5.0).checks["deviation"]


def test_lqr_holds_the_analytic_offset_under_a_torque_step_on_the_ideal_plant():
    """Without friction or an integrator the yaw settles where the motors balance the torque:
    2 |Kyp| K0 e = T, with K0 the LQR gain on the error."""
    from baselines import design_lqr

    p = get_profile("ideal").nominal
    card = run_suite(make_baseline("lqr", params=p), "disturbance", "ideal")
    rec = next(r for r in card.records if r["test"] == "torque_step")
    T = 0.03
    offset = T / (2 * abs(p.Kyp) * design_lqr(p).K[0])
    yaw = card.series["yaw"][card.records.index(rec)]
    assert abs(yaw[-1]) == pytest.approx(offset, rel=1e-3)
    # the closed loop (damping ratio below 1) overshoots its final offset a little on the way
    assert math.degrees(offset) <= rec["max_deviation_deg"] <= 1.1 * math.degrees(offset)
    assert rec["recovery_time_s"] == math.inf and not rec["passed"]


def test_the_impulse_test_moves_the_yaw_at_once_by_the_rate_it_gives():
    p = get_profile("ideal").nominal
    card = run_suite(make_baseline("pd", params=p), "disturbance", "ideal")
    j = [r["test"] for r in card.records].index("torque_impulse")
    k = int(round(DISTURBANCE_ONSET / DT))
    yaw = card.series["yaw"][j]
    # over the first period after the knock the controller has not yet reacted beyond its held voltage (0 at rest)
    w0 = 0.005 / p.Jy
    a = p.Dy / p.Jy
    assert yaw[k + 1] - yaw[k] == pytest.approx(w0 * -math.expm1(-a * DT) / a, rel=1e-9)


def test_the_kalman_observer_halves_the_deviation_of_a_gyro_bias_step():
    """LQI trusts the gyro: a bias b makes it hold e = Kd b / Kp; the observer estimates the bias."""
    lqi = run_suite(make_baseline("lqi"), "disturbance", "lab")
    kal = run_suite(make_baseline("kalman-lqi"), "disturbance", "lab")

    def dev(card):
        return next(r for r in card.records if r["test"] == "gyro_bias_step")["max_deviation_deg"]

    assert dev(kal) < 0.7 * dev(lqi)


def test_the_shipped_agent_tracks_with_about_half_of_lqis_rms_error():
    from agents.policies.loading import load_policy

    agent, dt = load_policy("pretrained")
    a = run_suite(agent, "tracking", "lab", dt=dt)
    b = run_suite(make_baseline("lqi"), "tracking", "lab")
    ratio = {x["test"]: x["rms_error_deg"] / y["rms_error_deg"] for x, y in zip(a.records, b.records, strict=True)}
    # measured (the SAC agent shipped since 0.3): 0.52, 0.48, 0.49, 0.57 on the sines of 0.05 to 0.5 Hz
    # and 0.70 on the ramp, which it follows with half of LQI's lag
    assert all(ratio[t] < 0.65 for t in ("sine_0.05Hz", "sine_0.1Hz", "sine_0.2Hz", "sine_0.5Hz")), ratio
    assert ratio["ramp_20dps"] < 0.8, ratio
    lags = {x["test"]: (x["lag_s"], y["lag_s"]) for x, y in zip(a.records, b.records, strict=True)}
    assert all(la < lb for la, lb in lags.values()), lags


def test_every_suite_runs_on_every_profile_and_keeps_its_tests():
    names = {"disturbance": [t.name for t in disturbance_tests()], "tracking": [t.name for t in tracking_tests()]}
    assert names["disturbance"] == [
        "torque_step",
        "torque_impulse",
        "random_torque",
        "gyro_bias_step",
        "encoder_glitch",
        "encoder_drop",
    ]
    assert names["tracking"] == ["sine_0.05Hz", "sine_0.1Hz", "sine_0.2Hz", "sine_0.5Hz", "ramp_20dps"]
    for suite in ("disturbance", "tracking"):
        card = run_suite(make_baseline("lqi"), suite, "randomized", n_plants=2, record=False)
        assert [r["test"] for r in card.records] == names[suite] * 2
        assert {r["draw"] for r in card.records} == {0, 1}
    assert SUITES == ("protocol", "disturbance", "tracking")
    with pytest.raises(ValueError, match="unknown suite 'wind'; allowed"):
        run_suite(make_baseline("lqi"), "wind")


def test_the_tracking_suite_scores_from_its_start_window():
    card = run_suite(make_baseline("lqi"), "tracking", "ideal")
    j = 0
    t, y, r = card.series["t"], card.series["yaw"][j], card.series["reference"][j]
    m = t >= TRACKING_FROM - 1e-9
    expected = math.degrees(math.sqrt(np.mean((y[m] - r[m]) ** 2)))
    assert card.records[j]["rms_error_deg"] == pytest.approx(expected, rel=1e-9)


def test_the_names_of_0_4_still_work_for_one_release_and_say_what_replaces_them():
    """One name for one thing: the protocol's suite is "protocol" (not "lab", a profile), a record's plant index
    is its ``draw``, and lists of AeroParams are params; the old spellings warn and give the same answer."""
    from halfquad_gym import benchmark, suites
    from halfquad_gym.benchmark import run_protocol

    lqi = make_baseline("lqi")
    with pytest.warns(DeprecationWarning, match=r'run_suite\(suite="lab"\) is deprecated .* use suite="protocol"'):
        old = run_suite(lqi, "lab", "randomized", n_plants=2, record=False)
    new = run_suite(lqi, "protocol", "randomized", n_plants=2, record=False)
    assert old.records == new.records and {r["draw"] for r in new.records} == {0, 1}
    assert all("plant" not in r for r in new.records)
    for module in (suites, benchmark):
        for was, now in (("randomized_plants", "randomized_params"), ("validation_plants", "validation_params")):
            with pytest.warns(DeprecationWarning, match=f"{module.__name__}.{was} is deprecated .*{now}"):
                assert getattr(module, was) is suites.__dict__[now]
    env = HalfQuadYawEnv(profile="lab", episode_seconds=20.0)
    with pytest.warns(DeprecationWarning, match=r"run_protocol\(plant=\) is deprecated .* use draw="):
        by_plant = run_protocol(lqi, env=env, plant=0, record=False)
    assert by_plant.records == run_protocol(lqi, env=env, draw=0, record=False).records
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        suites.no_such_name  # noqa: B018
