"""Disturbances: each kind's physics against an analytic answer, seeding, validation."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import halfquad_gym  # noqa: F401  (registers the envs)
from halfquad_gym import dynamics
from halfquad_gym.disturbances import (
    EncoderDrop,
    EncoderGlitch,
    GyroBiasStep,
    OneOf,
    RandomTorque,
    TorqueImpulse,
    TorqueStep,
    make_disturbances,
    realize,
)
from halfquad_gym.params import AeroParams, get_profile
from halfquad_gym.vector import HalfQuadYawVectorEnv

DT = 0.02


def _run(disturbance, profile="ideal", steps=100, params=None, action=0.0, seed=0):
    env = gym.make("HalfQuadYaw-v1", profile=profile, params=params, schedule="step", disturbance=disturbance)
    obs, info = env.reset(seed=seed, options={"initial_yaw": 0.0})
    rows = [(obs, info)]
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.array([action]))
        rows.append((obs, info))
    return rows


def test_a_torque_step_on_the_ideal_plant_is_the_closed_form_response():
    p = get_profile("ideal").nominal
    T, k0 = 0.02, 25
    rows = _run(TorqueStep(T, start=k0 * DT))
    a, g = p.Dy / p.Jy, T / p.Jy
    for k, (_, info) in enumerate(rows):
        s = max(k - k0, 0) * DT  # time since the step
        w = g / a * -math.expm1(-a * s)
        psi = g / a * (s + math.expm1(-a * s) / a)
        assert info["yaw_rate"] == pytest.approx(w, rel=1e-12, abs=1e-15)
        assert info["yaw"] == pytest.approx(psi, rel=1e-12, abs=1e-15)
        assert info["disturbance_torque"] == (T if k > k0 else 0.0)


def test_a_torque_step_ends_after_its_duration():
    rows = _run(TorqueStep(0.02, start=0.2, duration=0.3), steps=40)
    torque = [info["disturbance_torque"] for _, info in rows[1:]]  # held over the period before each sample
    assert torque == [0.02 if 10 <= k < 25 else 0.0 for k in range(40)]


def test_a_torque_is_the_equivalent_voltage_behind_the_lag():
    """Without lag a torque T acts as the voltage -T/(2 Kyp); with lag it does not go through the lag:
    the frictionless aero2 plant against expm of [psi, psi', v] driven by u and T."""
    lab = get_profile("lab").nominal
    coef = dynamics.plant_coefficients(lab, DT)
    T = 0.03
    s0 = dynamics.PlantState(0.1, 0.5, 0.0)
    by_torque, _ = dynamics.step(coef, s0, 2.0, torque=T)
    by_voltage, _ = dynamics.step(coef, s0, 2.0 - T / (2 * lab.Kyp))
    np.testing.assert_allclose(by_torque[:2], by_voltage[:2], rtol=1e-14)

    p = replace(get_profile("aero2").nominal, coulomb_friction=0.0, static_friction=0.0)
    coef = dynamics.plant_coefficients(p, DT)
    a, b, lam = p.Dy / p.Jy, -2 * p.Kyp / p.Jy, 1 / p.thrust_lag
    # x = [psi, w, v, u, T]: u and T held
    M = np.zeros((5, 5))
    M[0, 1] = 1
    M[1, 1], M[1, 2], M[1, 4] = -a, b, 1 / p.Jy
    M[2, 2], M[2, 3] = -lam, lam
    x = np.array([0.1, 0.5, 1.0, 4.0, T])
    ref = scipy.linalg.expm(M * DT) @ x
    got, _ = dynamics.step(coef, dynamics.PlantState(*x[:3]), x[3], torque=T)
    np.testing.assert_allclose(got, ref[:3], rtol=1e-12, atol=1e-15)


def test_a_torque_below_the_static_friction_leaves_the_yaw_stuck_and_one_above_moves_it():
    lab = get_profile("lab").nominal
    stuck = _run(TorqueStep(0.9 * lab.static_friction), profile="lab", steps=50)
    assert all(info["yaw"] == 0.0 and info["yaw_rate"] == 0.0 for _, info in stuck)
    # above it, the yaw breaks away at once and accelerates with (T - Fc)/Jy against the damping
    T = 1.5 * lab.static_friction
    moving = _run(TorqueStep(T), profile="lab", steps=50)
    a, c = lab.Dy / lab.Jy, (T - lab.coulomb_friction) / lab.Jy
    for k, (_, info) in enumerate(moving):
        assert info["yaw_rate"] == pytest.approx(c / a * -math.expm1(-a * k * DT), rel=1e-12, abs=1e-15)


def test_an_impulse_changes_the_rate_by_impulse_over_jy_then_the_rate_decays_freely():
    p = get_profile("ideal").nominal
    J, k0 = 0.004, 10
    rows = _run(TorqueImpulse(J, time=k0 * DT))
    a, dw = p.Dy / p.Jy, J / p.Jy
    for k, (_, info) in enumerate(rows):
        s = (k - k0) * DT
        assert info["yaw_rate"] == pytest.approx(dw * math.exp(-a * s) if k > k0 else 0.0, rel=1e-12)
        assert info["yaw"] == pytest.approx(dw * -math.expm1(-a * s) / a if k > k0 else 0.0, rel=1e-12)


def test_an_impulse_lands_at_the_first_control_instant_at_or_after_its_time_and_none_at_the_last():
    """As TorqueImpulse's docstring says: ``ceil(time / dt)`` periods in, and one due at the episode's last
    instant (or later) is not applied."""
    rng = np.random.default_rng(0)
    steps = 50
    for time, at in ((0.0, 0), (10 * DT, 10), (10.2 * DT, 11), (10.9 * DT, 11), ((steps - 1) * DT, steps - 1)):
        trace = realize(make_disturbances(TorqueImpulse(0.003, time=time)), rng, DT, steps)
        assert np.flatnonzero(trace.impulse).tolist() == [at] and trace.impulse[at] == 0.003, time
    for late in (steps * DT, (steps - 0.5) * DT, 10.0):
        assert not np.any(realize(make_disturbances(TorqueImpulse(0.003, time=late)), rng, DT, steps).impulse)


def test_an_impulse_right_after_the_reset_kicks_a_yaw_at_rest_through_its_static_friction():
    lab = get_profile("lab").nominal
    rows = _run(TorqueImpulse(0.01), profile="lab", steps=1)
    # Coulomb friction and damping slow it over the period: w = w0 e^-at - (Fc/Jy) E(a, dt)
    a, w0, fc = lab.Dy / lab.Jy, 0.01 / lab.Jy, lab.coulomb_friction / lab.Jy
    assert rows[1][1]["yaw_rate"] == pytest.approx(w0 * math.exp(-a * DT) + fc * math.expm1(-a * DT) / a, rel=1e-12)


def test_random_torque_has_its_stated_std_and_correlation():
    std, bw = 0.01, 2.0
    c = math.exp(-2 * math.pi * bw * DT)
    xs = np.concatenate(
        [realize(make_disturbances(RandomTorque(std, bw)), np.random.default_rng(s), DT, 5000).torque for s in range(8)]
    )
    # 40 000 samples with a correlation time of 1/(2 pi bw) = 4 samples: the std to about 1 %, rho to 0.01
    assert np.std(xs) == pytest.approx(std, rel=0.04)
    x = xs.reshape(8, -1)
    rho = np.mean(x[:, 1:] * x[:, :-1]) / np.mean(x * x)
    assert rho == pytest.approx(c, abs=0.02)


def test_random_torque_is_seeded_by_the_reset_seed():
    d = RandomTorque(0.01, 1.0)
    a = [info["disturbance_torque"] for _, info in _run(d, seed=3, steps=20)]
    b = [info["disturbance_torque"] for _, info in _run(d, seed=3, steps=20)]
    c = [info["disturbance_torque"] for _, info in _run(d, seed=4, steps=20)]
    assert a == b and a != c


def test_a_gyro_bias_step_shifts_the_gyro_from_its_start():
    rows = _run(GyroBiasStep(0.1, start=0.5), steps=50, action=0.3)
    for k, (obs, info) in enumerate(rows):
        assert float(obs[1]) == pytest.approx(info["yaw_rate"] + (0.1 if k >= 25 else 0.0), abs=1e-6)


def test_encoder_glitches_offset_single_samples_by_their_size():
    size = math.radians(3.0)
    rows = _run(EncoderGlitch(0.3, size=size), profile="lab", steps=400, action=0.2)
    q = get_profile("lab").nominal.encoder_resolution
    off = np.array([info["measured_yaw"] - np.rint(info["yaw"] / q) * q for _, info in rows])
    hit = np.abs(off) > 1e-9
    np.testing.assert_allclose(np.abs(off[hit]), size, rtol=1e-9)
    assert 0.2 < hit.mean() < 0.4 and (off[hit] > 0).any() and (off[hit] < 0).any()


def test_a_dropped_encoder_sample_repeats_the_previous_reading():
    rows = _run(EncoderDrop(1.0, start=0.2, duration=0.2), steps=30, action=0.5)
    meas = [info["measured_yaw"] for _, info in rows]
    assert all(meas[k] == meas[9] for k in range(10, 20))
    assert all(meas[k] == rows[k][1]["yaw"] for k in list(range(10)) + list(range(20, 31)))


def test_ranges_are_drawn_per_episode_within_them():
    d = make_disturbances(TorqueStep((0.01, 0.02), start=(1.0, 2.0)))
    draws = [realize(d, np.random.default_rng(s), DT, 200) for s in range(20)]
    levels = [tr.torque.max() for tr in draws]
    starts = [np.flatnonzero(tr.torque)[0] * DT for tr in draws]
    assert all(0.01 <= x <= 0.02 for x in levels) and len(set(levels)) == 20
    assert all(1.0 <= s <= 2.0 + DT for s in starts)


def test_one_of_draws_each_choice_and_none():
    d = make_disturbances(OneOf((TorqueStep(0.01), None, {"kind": "gyro_bias_step", "bias": 0.1})))
    picks = set()
    for s in range(30):
        tr = realize(d, np.random.default_rng(s), DT, 10)
        picks.add((bool(tr.torque.any()), bool(tr.gyro_bias.any())))
    assert picks == {(True, False), (False, False), (False, True)}


def test_the_dict_form_round_trips():
    ds = (TorqueStep(0.02, start=(1, 2)), RandomTorque(0.01, 3.0), EncoderDrop(0.1), OneOf((TorqueImpulse(0.01),)))
    back = make_disturbances(json.loads(json.dumps([d.to_dict() for d in ds])))
    assert back == ds


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("torque", "disturbance must be None, a disturbance"),
        ({"kind": "wind"}, "'kind' must be one of"),
        ({"kind": "torque_step", "torq": 0.1}, "unknown field(s) ['torq']"),
        ({"kind": "torque_step"}, "needs the fields"),
        (TorqueStep, "disturbance must be"),
        ({"kind": "torque_step", "torque": "0.1"}, "TorqueStep.torque must be a number in [-10, 10] N m"),
        ({"kind": "torque_step", "torque": True}, "TorqueStep.torque must be a number"),
        ({"kind": "torque_step", "torque": math.nan}, "TorqueStep.torque"),
        ({"kind": "torque_step", "torque": 0.1, "start": -1}, "TorqueStep.start must be a number in [0, inf] s"),
        ({"kind": "torque_step", "torque": 0.1, "duration": 0}, "TorqueStep.duration must be a number in (0, inf] s"),
        ({"kind": "torque_step", "torque": (0.2, 0.1)}, "low <= high"),
        ({"kind": "random_torque", "std": 0.1, "bandwidth": 0}, "RandomTorque.bandwidth"),
        ({"kind": "encoder_drop", "probability": 1.5}, "EncoderDrop.probability must be a number in [0, 1]"),
        ({"kind": "one_of", "choices": []}, "at least one"),
        ({"kind": "one_of", "choices": [None], "weights": [-1]}, "OneOf.weights"),
    ],
)
def test_bad_disturbances_fail_loudly_naming_what_is_allowed(spec, message):
    with pytest.raises(ValueError) as exc:
        make_disturbances(spec)
    assert message in str(exc.value)


def test_a_bad_reset_disturbance_leaves_the_episode_as_it_was():
    env = gym.make("HalfQuadYaw-v1", profile="lab", disturbance=TorqueStep(0.02))
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = env.step(np.array([0.1]))
    with pytest.raises(ValueError, match="TorqueStep.torque"):
        env.reset(seed=1, options={"disturbance": {"kind": "torque_step", "torque": 99}})
    _, _, _, _, after = env.step(np.array([0.1]))
    assert after["time"] == pytest.approx(6 * DT) and after["disturbance_torque"] == 0.02


def test_a_disturbance_on_a_plant_that_is_not_simulated_is_refused():
    from halfquad_gym.plant import SimulatedPlant

    with pytest.raises(ValueError, match="acts on the simulated plant"):
        gym.make("HalfQuadYaw-v1", plant=SimulatedPlant("lab", DT), disturbance=TorqueStep(0.01))


def test_the_vector_env_takes_one_disturbance_per_sub_env_and_matches_the_single_env():
    T = 0.02
    venv = HalfQuadYawVectorEnv(3, profile="ideal", schedule="step")
    venv.reset(seed=0, options={"initial_yaw": 0.0, "disturbance": [None, [TorqueStep(T)], [TorqueImpulse(0.004)]]})
    for _ in range(20):
        _, _, _, _, info = venv.step(np.zeros((3, 1)))
    single = {
        name: _run(d, steps=20)[-1][1]["yaw"]
        for name, d in (("torque", TorqueStep(T)), ("impulse", TorqueImpulse(0.004)))
    }
    assert info["yaw"][0] == 0.0
    assert info["yaw"][1] == pytest.approx(single["torque"], rel=1e-12)
    assert info["yaw"][2] == pytest.approx(single["impulse"], rel=1e-12)
    np.testing.assert_array_equal(info["disturbance_torque"], [0.0, T, 0.0])
    with pytest.raises(ValueError, match="must hold 3 lists"):
        venv.reset(options={"disturbance": [None, None]})


def test_scorecards_are_the_records_of_their_protocol_version():
    """Every baseline and the shipped agent on the three profiles, against ``data/scorecards.json``
    (written by ``data/make_records.py`` for the protocol's current version).

    Adding disturbances, the Aero 2's lag-aware designs and the other features since left these
    unchanged.  The baselines (float64 numpy) match to 1e-9.  The agent's float32 network answers
    differ in their last bits with torch's thread count and with the CPU's kernels (AVX2 or
    AVX-512), and its closed loop carries them on: on a CPU other than the recording one its
    metrics moved by up to 6e-4 relative (an e_ss on ``ideal``), and no pass or fail changed.  So
    the agent's floats are held to 2e-3 (or 1e-3 absolute) and its every pass flag exactly; the
    records were made with one torch thread."""
    torch = pytest.importorskip("torch")

    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import run_protocol

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        _compare_with_records(load_policy, run_protocol)
    finally:
        torch.set_num_threads(threads)


def _compare_with_records(load_policy, run_protocol):
    from halfquad_gym.benchmark import PROTOCOL_VERSION

    ref = json.loads((Path(__file__).parent / "data" / "scorecards.json").read_text())
    assert ref.pop("protocol_version") == PROTOCOL_VERSION, "regenerate the records: tests/data/make_records.py"
    for key, records in ref.items():
        profile, name = key.split("/")
        policy, dt = load_policy(name, params=get_profile(profile).nominal)
        card = run_protocol(policy, profile=profile, dt=dt, name=name, record=False)
        assert len(card.records) == len(records)
        rel, abs_ = (2e-3, 1e-3) if name == "pretrained" else (1e-9, 1e-12)  # float32 network vs float64 designs
        for got, want in zip(card.records, records, strict=True):
            for field, value in want.items():
                if isinstance(value, float):
                    assert got[field] == pytest.approx(value, rel=rel, abs=abs_), (key, got["test"], field)
                elif value is None:  # the plant index of a fixed profile, or a metric that is NaN
                    assert got[field] is None or math.isnan(got[field]), (key, got["test"], field)
                else:
                    assert got[field] == value, (key, got["test"], field)


def test_an_aero_params_without_kyp_cannot_exist_so_the_torque_voltage_is_finite():
    with pytest.raises(ValueError, match="Kyp must be nonzero"):
        AeroParams(Kyp=0.0)
