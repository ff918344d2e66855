"""The time-optimal limit against two independent computations: a brute-force bang-bang
search through the exact simulator, and a minimum-time linear program over the sampled plant."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from halfquad_gym import dynamics
from halfquad_gym.limits import budget_limits, switch_time, time_optimal
from halfquad_gym.params import get_profile

DT = 0.02
SIZES_DEG = (10.0, 45.0, 90.0, 120.0)


def _brute_force(params, distance, dt=1e-3):
    """Shortest full-then-reverse voltage run of the exact simulator (period ``dt``) that stops at or
    beyond ``distance``: bisection over the switch period.  Returns the stop time, s."""
    coef = dynamics.plant_coefficients(replace(params, thrust_lag=0.0), dt)
    V = params.voltage_limit
    sign = 1.0 if params.Kyp < 0 else -1.0  # the voltage that turns the yaw positive

    def run(k1):
        s = dynamics.rest_state(0.0)
        for _ in range(k1):
            s, _ = dynamics.step(coef, s, sign * V)
        k = k1
        while s.omega > 0.0:
            s, _ = dynamics.step(coef, s, -sign * V)
            k += 1
        return s.psi, k * dt

    lo, hi = 0, 1
    while run(hi)[0] < distance:
        hi *= 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if run(mid)[0] < distance else (lo, mid)
    return run(hi)[1]


def _lp_min_samples(params, distance, dt=DT):
    """Fewest periods N of a sampled controller (|u| <= V, held over each period) that bring the
    plant from rest to rest at ``distance``: feasibility LPs over N on the ZOH model (expm), with
    the Coulomb friction as a constant drag while the yaw moves forward (rates kept >= 0)."""
    a, J = params.Dy / params.Jy, params.Jy
    b = abs(2 * params.Kyp) / J
    A = np.array([[0.0, 1.0], [0.0, -a]])
    M = scipy.linalg.expm(np.block([[A, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) * dt)
    Ad, Gd = M[:2, :2], M[:2, 2]  # x+ = Ad x + Gd * (acceleration held over the period)
    f = params.coulomb_friction / J

    def feasible(N):
        # x_N = sum_k Ad^(N-1-k) Gd (b u_k - f), and every rate x_k[1] >= 0
        powers = [np.linalg.matrix_power(Ad, j) for j in range(N)]
        cols = np.array([powers[N - 1 - k] @ Gd for k in range(N)]).T  # 2 x N
        A_eq, b_eq = b * cols, np.array([distance, 0.0]) + f * cols.sum(axis=1)
        rows = []
        for m in range(1, N):
            r = np.zeros(N)
            for k in range(m):
                r[k] = -(powers[m - 1 - k] @ Gd)[1] * b
            rows.append((r, -f * sum((powers[m - 1 - k] @ Gd)[1] for k in range(m))))
        A_ub = np.array([r for r, _ in rows]) if rows else None
        b_ub = np.array([c for _, c in rows]) if rows else None
        V = params.voltage_limit
        res = scipy.optimize.linprog(np.zeros(N), A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=[(-V, V)] * N)
        return res.status == 0

    N = 1
    while not feasible(N):
        N += 1
    return N


@pytest.mark.parametrize("profile", ["ideal", "lab"])
@pytest.mark.parametrize("size_deg", SIZES_DEG)
def test_the_limit_is_the_brute_force_bang_bang_optimum_of_the_exact_simulator(profile, size_deg):
    p = get_profile(profile).nominal
    D = math.radians(size_deg)
    T = time_optimal(p, D)
    bf = _brute_force(p, D)
    # the search switches on a 1 ms grid, so it stops up to a few fine periods late, never early
    assert T - 1e-9 <= bf <= T + 3e-3
    assert abs(bf - T) <= DT  # to one control sample, as promised


@pytest.mark.parametrize("profile", ["ideal", "lab"])
@pytest.mark.parametrize("size_deg", SIZES_DEG)
def test_the_limit_is_within_one_sample_of_the_minimum_time_linear_program(profile, size_deg):
    p = get_profile(profile).nominal
    D = math.radians(size_deg)
    T = time_optimal(p, D)
    N = _lp_min_samples(p, D)
    # a sampled controller can only be slower than the continuous limit, and by at most a sample
    assert T - 1e-9 <= N * DT <= T + DT


def test_the_switch_comes_before_the_halfway_time_and_the_moves_get_slower_with_friction_and_damping():
    ideal = get_profile("ideal").nominal
    D = math.radians(90)
    t1, T = switch_time(ideal, D)
    assert T / 2 < t1 < T  # damping helps the braking: the yaw accelerates for longer than it brakes
    assert time_optimal(replace(ideal, coulomb_friction=0.01, static_friction=0.01), D) > T
    # without damping, the double integrator's closed form 2 sqrt(D / B)
    B = abs(2 * ideal.Kyp) * ideal.voltage_limit / ideal.Jy
    assert time_optimal(replace(ideal, Dy=0.0), D) == pytest.approx(2 * math.sqrt(D / B), rel=1e-12)


def test_the_limit_grows_with_the_distance_and_falls_with_the_voltage():
    p = get_profile("lab").nominal
    times = [time_optimal(p, math.radians(d)) for d in (1, 10, 45, 90, 180, 360)]
    assert times == sorted(times) and time_optimal(p, 0.0) == 0.0
    assert time_optimal(p, 1.0, voltage=12.0) > time_optimal(p, 1.0)
    assert time_optimal(p, 1.0, voltage=1e6) == time_optimal(p, 1.0)  # never above the plant's limit
    lo, hi = budget_limits(p, math.radians(90))
    assert lo < hi < 1.01 * lo


def test_a_thrust_too_weak_to_break_the_static_friction_gives_no_limit():
    p = get_profile("lab").nominal
    weak = abs(p.static_friction / (2 * p.Kyp)) * 0.9  # V
    assert time_optimal(p, 1.0, voltage=weak) == math.inf


def test_a_lagged_plant_gets_the_lag_free_plants_limit():
    p = get_profile("aero2").nominal
    assert time_optimal(p, 1.0) == time_optimal(replace(p, thrust_lag=0.0), 1.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_bad_distance_or_voltage_fails_loudly(bad):
    p = get_profile("lab").nominal
    with pytest.raises(ValueError, match="distance must be a finite angle"):
        time_optimal(p, bad)
    with pytest.raises(ValueError, match="voltage must be a positive number"):
        time_optimal(p, 1.0, voltage=-1.0)


@pytest.mark.parametrize("profile", ["ideal", "lab", "randomized"])
def test_no_policy_beats_the_time_optimal_limit_on_any_test(profile):
    """Every baseline and the shipped agent, on every step of the protocol and of larger steps: the
    peak comes no sooner than the limit for the distance to that peak, up to one sample (the sampled
    peak can follow the true one by up to a period).  This fails if any policy ever beats physics."""
    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import run_protocol

    pytest.importorskip("osqp")
    for name in ("pd", "lqr", "lqi", "kalman-lqi", "mpc", "pretrained"):
        policy, dt = load_policy(name, params=get_profile(profile).nominal)
        for steps in ((10.0, 45.0, 90.0), (120.0, 180.0)):
            card = run_protocol(policy, profile, dt=dt, steps_deg=steps, n_plants=5, name=name)
            for r in card.records:
                start = -45.0 if r["test"] == "lab_square" else 0.0
                distance = math.radians(abs(r["peak_value_deg"] - start))
                plant = get_profile(profile).nominal if r["draw"] is None else _protocol_plant(profile, r["draw"])
                assert r["peak_time_s"] >= time_optimal(plant, distance) - dt, (name, r["test"], r["draw"])
                assert r["time_optimal_s"] == pytest.approx(
                    time_optimal(plant, math.radians(r["setpoint_deg"] - start))
                )


def _protocol_plant(profile, index):
    from halfquad_gym.benchmark import randomized_params

    return randomized_params(get_profile(profile), 5)[index]
