import math
import subprocess
import sys

import control
import numpy as np
import pytest
import scipy.linalg

import baselines
from baselines import (
    BASELINES,
    KalmanLQI,
    LQIController,
    PDController,
    design_kalman,
    design_lqi,
    design_lqr,
    design_pd,
    make_baseline,
)
from halfquad_gym import model
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.params import AeroParams, get_profile


def test_pd_matches_the_guide_script():
    d = design_pd(po=7.5, tp=1.25)
    assert round(d.kp, 4) == 43.2128
    assert round(d.kd, 4) == 12.8045


def test_pd_design_meets_its_specs_on_the_linear_model():
    """The closed loop of guide eq. 3.1 has exactly the designed overshoot and peak time."""
    p = AeroParams()
    d = design_pd(po=5.0, tp=1.5, params=p)
    G = model.transfer_function(p)
    K, tau = p.K, p.tau
    cl = control.tf([K * d.kp / tau], [1, (1 + K * d.kd) / tau, K * d.kp / tau])
    info = control.step_info(cl, T=np.linspace(0, 10, 20001))
    assert info["Overshoot"] == pytest.approx(5.0, abs=1e-3)
    assert info["PeakTime"] == pytest.approx(1.5, abs=1e-3)
    assert d.zeta == pytest.approx(-math.log(0.05) / math.sqrt(math.log(0.05) ** 2 + math.pi**2))
    # same closed loop from the transfer function and the PD law
    pd_loop = control.feedback(d.kp * G, 1 + (d.kd / d.kp) * control.tf([1, 0], [1]))
    assert np.allclose(np.sort_complex(control.poles(pd_loop)), np.sort_complex(control.poles(cl)))


@pytest.mark.parametrize("bad", [{"po": 0}, {"po": 100}, {"tp": 0}, {"tp": -1}])
def test_pd_design_rejects_bad_specs(bad):
    with pytest.raises(ValueError):
        design_pd(**{"po": 7.5, "tp": 1.25, **bad})


def test_pd_controller_single_and_batch():
    c = PDController(43.2128, 12.8045)
    obs = np.array([[0.1, 0.2, 0.5, 0.0, 0.0], [-0.1, 0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0, 0.0]], np.float32)
    a, s = c.predict(obs)
    assert a.shape == (3, 1) and s is None
    assert a[0, 0] == pytest.approx((43.2128 * 0.1 - 12.8045 * 0.2) / 24, rel=1e-5)
    assert a[2, 0] == 1.0  # saturated
    a1, _ = c.predict(obs[0])
    assert a1.shape == (1,) and a1[0] == a[0, 0]
    with pytest.raises(ValueError, match="shape"):
        c.predict(np.zeros(3))


def test_lqr_gain_equals_control_lqr_and_scalar_riccati():
    p = AeroParams()
    d = design_lqr(p, Q=(50.0, 2.0), R=0.2)
    sys = model.state_space(p)
    K, S, E = control.lqr(sys.A, sys.B, np.diag([50.0, 2.0]), 0.2)
    assert np.allclose(d.K, np.asarray(K).ravel())
    # independent check: continuous ARE by scipy
    P = scipy.linalg.solve_continuous_are(sys.A, sys.B, np.diag([50.0, 2.0]), np.array([[0.2]]))
    assert np.allclose(d.K, (sys.B.T @ P / 0.2).ravel())
    # analytic: for a double-integrator-like plant K0 = sqrt(q1 / R)
    assert d.K[0] == pytest.approx(math.sqrt(50.0 / 0.2), rel=1e-9)
    assert np.all(np.real(d.poles) < 0)


def test_lqi_gain_equals_control_lqr_on_augmented_plant():
    from baselines.lqr import lqi_system

    p = AeroParams()
    d = design_lqi(p)
    A, B = lqi_system(p)
    K, _, _ = control.lqr(A, B, d.Q, d.R)
    assert np.allclose(d.K, np.asarray(K).ravel())
    assert d.K[0] == pytest.approx(math.sqrt(d.Q[0, 0] / d.R[0, 0]), rel=1e-9)  # integral gain sqrt(qz/R)
    assert np.all(np.real(d.poles) < 0)


def test_lqi_integrator_resets_and_does_not_wind_up():
    c = LQIController(design_lqi(), dt=0.02)
    obs = np.array([[0.01, 0.0, 0.5, 0.0, 0.0]], np.float32)  # small error inside the 0.9 deg band
    _, st = c.predict(obs)
    for _ in range(50):
        _, st = c.predict(obs, st, episode_start=np.array([False]))
    assert st[0, 0] < 0  # z integrates psi - r = -e
    _, st2 = c.predict(np.array([[0.01, 0.0, 0.7, 0.0, 0.0]], np.float32), st, np.array([False]))
    assert st2[0, 0] == pytest.approx(-0.01 * 0.02, rel=1e-5)  # new setpoint: restarted
    _, st3 = c.predict(obs, st, episode_start=np.array([True]))
    assert st3[0, 0] == pytest.approx(-0.01 * 0.02, rel=1e-5)  # episode start: restarted
    big = np.array([[1.0, 0.0, 0.5, 0.0, 0.0]], np.float32)  # outside the band, saturated
    _, s4 = c.predict(big)
    for _ in range(100):
        _, s4 = c.predict(big, s4, np.array([False]))
    assert s4[0, 0] == 0.0


def test_kalman_gain_matches_control_dlqe():
    kf = design_kalman(0.02)
    L, P, _ = control.dlqe(kf.A, np.eye(3), kf.C, kf.Q, kf.R)
    # dlqe gives the predictor form: L = A M with M the measurement-update gain
    assert np.allclose(np.asarray(L), kf.A @ kf.M, atol=1e-9)
    assert np.allclose(np.asarray(P), kf.P, rtol=1e-6, atol=1e-14)


def test_kalman_rate_estimate_beats_the_raw_gyro_on_lab():
    env = HalfQuadYawEnv(profile="lab", schedule="lab_square")
    policy = make_baseline("kalman-lqi", dt=env.dt)
    obs, info = env.reset(seed=1)
    state, start = None, np.array([True])
    err_kf, err_gyro = [], []
    for _ in range(env.n_steps):
        a, state = policy.predict(obs[None], state, start)
        start = np.array([False])
        obs, _, _, _, info = env.step(a[0])
        # state holds the estimate after this observation's update at the next predict
        _, st_now = policy.predict(obs[None], state, start)
        err_kf.append(st_now[0, 1] - info["yaw_rate"])
        err_gyro.append(obs[1] - info["yaw_rate"])
    rms_kf, rms_gyro = np.sqrt(np.mean(np.square(err_kf))), np.sqrt(np.mean(np.square(err_gyro)))
    assert rms_kf < rms_gyro


def test_kalman_lqi_is_stateful_per_env():
    policy = make_baseline("kalman-lqi")
    obs = np.array([[0.1, 0.01, 0.0, 0.0, 0.0], [0.2, -0.01, 0.0, 0.0, 0.0]], np.float32)
    a, st = policy.predict(obs)
    assert st.shape == (2, 5)
    # the first setpoint is the frame's 0: the yaw estimate is -error, the bias the gyro reading
    assert st[:, 0] == pytest.approx([-0.1, -0.2], abs=1e-6) and st[:, 2] == pytest.approx([0.01, -0.01], abs=1e-6)
    # a setpoint step of 0.5 rad in row 0 (its error grows by as much) does not move its yaw estimate
    nxt = np.array([[0.6, 0.01, 0.5, 0.0, 0.0], [0.2, -0.01, 0.0, 0.0, 0.0]], np.float32)
    _, st2 = policy.predict(nxt, st, np.zeros(2, bool))
    assert st2[:, 4] == pytest.approx([0.5, 0.0]) and st2[:, 0] == pytest.approx(st[:, 0], abs=1e-6)
    assert isinstance(policy, KalmanLQI)


def test_unknown_baseline():
    with pytest.raises(ValueError, match="unknown baseline 'hinf'.*kalman-lqi.*mpc"):
        make_baseline("hinf")


def test_the_catalogue_loads_without_the_design_libraries():
    """Reading BASELINES (the command line's help) imports no python-control; a controller loads its module."""
    code = (
        "import sys; from baselines import BASELINES; assert 'control' not in sys.modules, 'control imported'; "
        "import baselines; assert baselines.design_lqr.__module__ == 'baselines.lqr'; "
        "assert 'control' in sys.modules; print(sorted(BASELINES))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(sorted(BASELINES))
    with pytest.raises(AttributeError, match="has no attribute 'hinf'"):
        baselines.hinf  # noqa: B018
    assert {"design_mpc", "Baseline", "BASELINES"} <= set(dir(baselines))


def test_the_help_and_the_design_choices_come_from_the_catalogue():
    from agents.cli import build_parser
    from agents.policies.loading import POLICY_HELP, policy_names

    for name in policy_names():
        assert f"{name} (" in POLICY_HELP, name
    assert "mpc (" in POLICY_HELP and "needs the [mpc] extra" in POLICY_HELP
    design = next(
        a for a in build_parser()._subparsers._group_actions[0].choices["design"]._actions if a.dest == "controller"
    )
    assert list(design.choices) == [n for n, e in BASELINES.items() if e.designable] == ["pd", "lqr", "lqi", "mpc"]


def test_baselines_use_the_nominal_model_only():
    lab = get_profile("lab").nominal
    d_lab, d_nom = design_lqr(lab), design_lqr(AeroParams())
    assert np.allclose(d_lab.K, d_nom.K)  # friction and sensors do not enter the design
