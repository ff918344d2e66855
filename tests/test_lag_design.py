"""Designs on the lag-aware model: the model against the exact plant, the gains against Riccati, the drive
estimate against the plant's own drive, the margins against the frequency response, and the Aero 2 at spec."""

import cmath
import math
from dataclasses import replace

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from baselines import KalmanLQI, LQIController, LQRController, design_kalman, design_lqi, design_lqr, make_baseline
from baselines.analysis import loop_margins, pd_gain, step_prediction
from baselines.lqr import LAG_LQ_R, LAG_LQI_Q, DriveEstimate, lqi_system
from baselines.pd import design_pd
from halfquad_gym import AeroParams, model
from halfquad_gym.benchmark import run_protocol, validation_params
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.params import AERO2_RANDOMIZATION, get_profile

AERO2 = get_profile("aero2").nominal
DT = 0.02


def test_lag_transfer_function_is_the_guide_model_times_the_lag():
    p = AERO2
    G = model.transfer_function(p)
    guide = model.transfer_function(replace(p, thrust_lag=0.0))
    for w in (0.1, 1.0, 6.0, 30.0):
        s = 1j * w
        assert complex(G(s)) == pytest.approx(complex(guide(s)) / (p.thrust_lag * s + 1), rel=1e-12)
    Gs = control.ss2tf(model.state_space(p))
    for w in (0.3, 3.0, 20.0):
        assert complex(Gs(1j * w)) == pytest.approx(complex(G(1j * w)), rel=1e-9)
    assert model.state_space(p).nstates == 3 and model.state_space(AeroParams()).nstates == 2
    assert not model.has_lag(AeroParams()) and model.has_lag(p)


def test_lag_model_discretised_equals_the_exact_simulator():
    """ZOH of the lag-aware model against the env's exact plant (no friction, ideal sensors), over 10 s."""
    p = replace(
        AERO2, coulomb_friction=0.0, static_friction=0.0, encoder_counts=0, gyro_noise_std=0.0, gyro_bias_std=0.0
    )
    d = control.c2d(model.state_space(p), DT, method="zoh")
    env = HalfQuadYawEnv(params=p, dt=DT, schedule="step", episode_seconds=12.0)
    env.reset(seed=0, options={"initial_yaw": 0.0})
    rng = np.random.default_rng(1)
    x = np.zeros(3)
    for _ in range(500):
        u = float(rng.uniform(-20, 20))
        _, _, _, _, info = env.step(np.array([u / p.voltage_limit], dtype=np.float32))
        x = d.A @ x + d.B[:, 0] * info["voltage"]
        assert info["yaw"] == pytest.approx(x[0], abs=1e-9)
        assert info["yaw_rate"] == pytest.approx(x[1], abs=1e-9)


def test_lag_lqr_and_lqi_gains_solve_the_riccati_equation():
    for design, (A, B) in (
        (design_lqr(AERO2), (model.state_space(AERO2).A, model.state_space(AERO2).B)),
        (design_lqi(AERO2), lqi_system(AERO2)),
    ):
        P = scipy.linalg.solve_continuous_are(A, B, design.Q, design.R)
        assert np.allclose(design.K, (B.T @ P / design.R[0, 0]).ravel(), rtol=1e-8)
        assert design.lag and np.all(np.real(design.poles) < 0)
    d = design_lqi(AERO2)
    assert len(d.K) == 4 and tuple(np.diag(d.Q)) == LAG_LQI_Q and d.R[0, 0] == LAG_LQ_R
    assert d.K[0] == pytest.approx(math.sqrt(d.Q[0, 0] / d.R[0, 0]), rel=1e-9)  # integral gain sqrt(qz/R)


def test_without_lag_the_designs_are_the_guide_models():
    lab = get_profile("lab").nominal
    a, b = design_lqi(lab), design_lqi(replace(AERO2, thrust_lag=0.0))
    assert len(a.K) == len(b.K) == 3 and not a.lag
    c = LQIController(a, DT, lab)
    assert c.drive is None and c.width == 1
    _, st = c.predict(np.zeros(5, np.float32))
    assert st.shape == (1, 1)


def test_weights_of_the_wrong_length_name_the_lag():
    with pytest.raises(ValueError, match="4 weights.*rotor lag"):
        design_lqi(AERO2, Q=(2.0, 236.0, 2.3))
    with pytest.raises(ValueError, match="needs the control period"):
        LQRController(design_lqr(AERO2), AERO2)
    with pytest.raises(ValueError, match="both have the rotor lag"):
        KalmanLQI(design_lqi(AERO2), design_kalman(DT, get_profile("lab").nominal), AERO2)


def test_drive_estimate_follows_the_plants_own_lagged_drive():
    """The estimate from the commands sent equals the simulator's lagged voltage (its state), period by period."""
    p = AERO2
    env = HalfQuadYawEnv(params=p, dt=DT, schedule="lab_square")
    obs, _ = env.reset(seed=3)
    est = DriveEstimate(p, DT)
    assert est.a == pytest.approx(math.exp(-DT / p.thrust_lag), rel=1e-12)
    assert est.b == pytest.approx(1 - est.a, rel=1e-12)
    ctl = make_baseline("lqi", DT, p)
    state, start = None, np.array([True])
    for _ in range(400):
        action, state = ctl.predict(obs[None], state, start)
        start = np.array([False])
        assert state[0, 1] == pytest.approx(float(env.unwrapped.plant.state.thrust), abs=1e-5)  # float32 prev_action
        obs, *_ = env.step(action[0])


@pytest.mark.parametrize("name", ["lqr", "lqi", "kalman-lqi", "mpc"])
def test_lag_aware_designs_meet_the_specs_on_the_aero2(name):
    """The acceptance of the Aero 2 issue: 7/7 on ``aero2`` and every test on ``aero2-randomized``."""
    pytest.importorskip("osqp") if name == "mpc" else None
    ctl = make_baseline(name, DT, AERO2)
    assert run_protocol(ctl, "aero2", DT, record=False).n_passed == 7
    ctl = make_baseline(name, DT, AERO2)
    card = run_protocol(ctl, "aero2-randomized", DT, record=False)
    assert card.n_passed == len(card.records) == 140


def test_pd_on_the_aero2_fails_as_its_lag_aware_prediction_says():
    d = design_pd(params=AERO2)
    lab = get_profile("lab").nominal
    on_lab = step_prediction(pd_gain(*design_pd(params=lab)[:2], lab), lab)
    assert on_lab.overshoot_pct == pytest.approx(7.5, abs=0.01) and on_lab.peak_time_s == pytest.approx(1.25, abs=0.01)
    pred = step_prediction(pd_gain(d.kp, d.kd, AERO2), AERO2)
    assert pred.overshoot_pct > 15  # the lag the guide's formula does not see
    card = run_protocol(make_baseline("pd", DT, AERO2), "aero2", DT, record=False)
    big = [r for r in card.records if r["test"] == "lab_square" or abs(float(r["test"][5:])) >= 45]
    assert len(big) == 5 and all(r["overshoot_pct"] > 15 and not r["passed"] for r in big)
    po = card.records[0]["overshoot_pct"]
    assert abs(po - pred.overshoot_pct) < 5  # the plant's friction and saturation move it a little


def _crossover(L, lo=0.05, hi=100.0):
    return scipy.optimize.brentq(lambda w: abs(L(1j * w)) - 1.0, lo, hi)


@pytest.mark.parametrize("profile", ["lab", "aero2"])
def test_margins_equal_the_frequency_response(profile):
    """Phase and delay margins of the PD loop, from the loop's frequency response by a root finder."""
    p = get_profile(profile).nominal
    d = design_pd(params=p)
    m = loop_margins(pd_gain(d.kp, d.kd, p), p)
    T = p.thrust_lag

    def L(s):
        return (d.kp + d.kd * s) * (-2 * p.Kyp) / ((p.Jy * s * s + p.Dy * s) * (T * s + 1))

    wc = _crossover(L)
    pm = 180.0 + math.degrees(cmath.phase(L(1j * wc)))
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-3)
    # at that delay the loop is marginally stable: |L| = 1 and phase -180 deg at wc
    assert cmath.phase(L(1j * wc) * cmath.exp(-1j * wc * m.delay_margin_s)) == pytest.approx(-math.pi, abs=1e-3)
    assert m.stable


def test_the_lag_eats_the_guide_pds_margin():
    d0 = design_pd(params=replace(AERO2, thrust_lag=0.0))
    free = loop_margins(pd_gain(d0.kp, d0.kd, replace(AERO2, thrust_lag=0.0)), replace(AERO2, thrust_lag=0.0))
    lagged = loop_margins(pd_gain(d0.kp, d0.kd, AERO2), AERO2)
    assert lagged.phase_margin_deg < free.phase_margin_deg - 30
    lq = design_lqi(AERO2)
    assert loop_margins(lq.K, AERO2, integral=True).phase_margin_deg > 55  # LQ's margin on the model it saw


def test_aero2_randomized_ranges_are_the_public_figures():
    prof = get_profile("aero2-randomized")
    r = prof.ranges()
    assert r["thrust_lag"] == pytest.approx((0.13, 0.19))
    assert r["Dy"] == pytest.approx((0.001, 0.0061))
    assert r["coulomb_friction"] == pytest.approx((0.0035, 0.005))
    assert r["static_friction"] == pytest.approx((0.006, 0.0095))
    assert r["Kyp"][0] == pytest.approx(1.15 * AERO2.Kyp) and r["Kyp"][1] == pytest.approx(0.85 * AERO2.Kyp)
    assert set(prof.randomization_sources or {}) == set(AERO2_RANDOMIZATION)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = prof.sample(rng)
        assert q.static_friction >= q.coulomb_friction
        assert (q.encoder_counts, q.gyro_noise_std) == (AERO2.encoder_counts, AERO2.gyro_noise_std)
    # the Aero 2's validation plants come from its own spread
    plants = validation_params("aero2")
    assert plants[0] == AERO2 and all(0.13 <= q.thrust_lag <= 0.19 for q in plants[1:])
