import math
from dataclasses import replace

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_plant import simulate

from halfquad_gym import dynamics as D
from halfquad_gym import model
from halfquad_gym.backend import Arrays, Floats
from halfquad_gym.params import AeroParams, get_profile, sample_params


def run(p, u_seq, dt, psi0=0.0):
    P = D.plant_coefficients(p, dt)
    s = D.rest_state(psi0)
    out = []
    for u in u_seq:
        s, _ = D.step(P, s, float(u))
        out.append(tuple(s))
    return np.array(out)


def piecewise_voltages(rng, n, dt, hold=0.5, scale=30.0):
    levels = rng.uniform(-scale, scale, size=int(n * dt / hold) + 2)
    return np.array([levels[int(k * dt / hold)] for k in range(n)])


@pytest.mark.parametrize("dt", [0.001, 0.002, 0.0137, 0.02, 0.05, 0.1])
def test_ideal_equals_zoh_transfer_function(dt):
    p = get_profile("ideal").nominal
    rng = np.random.default_rng(0)
    n = int(round(10.0 / dt))
    u = rng.uniform(-24, 24, size=n)
    sysd = control.c2d(model.state_space(p), dt, method="zoh")
    x = np.zeros(2)
    ref = []
    for uk in u:
        x = sysd.A @ x + sysd.B[:, 0] * uk
        ref.append(x.copy())
    ref = np.array(ref)
    got = run(p, u, dt)
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) < 1e-9
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) < 1e-9


@settings(max_examples=25, deadline=None)
@given(
    dt=st.floats(0.001, 0.1),
    # scipy's expm (the reference) loses the integrator term for entries near 1e-229,
    # so the damping is 0 or physically sized
    Dy=st.one_of(st.just(0.0), st.floats(1e-6, 0.2)),
    lag=st.one_of(st.just(0.0), st.floats(0.01, 1.0)),
    u=st.floats(-24, 24),
)
def test_linear_period_equals_matrix_exponential(dt, Dy, lag, u):
    """One period of the frictionless plant (with lag) vs scipy.linalg.expm."""
    p = AeroParams(Dy=Dy, thrust_lag=lag)
    a, b = Dy / p.Jy, -2 * p.Kyp / p.Jy
    x0 = np.array([0.3, -0.7, 5.0 if lag else u])
    if lag:
        A = np.array([[0, 1, 0, 0], [0, -a, b, 0], [0, 0, -1 / lag, 1 / lag], [0, 0, 0, 0]])
    else:
        A = np.array([[0, 1, 0, 0], [0, -a, b, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    ref = scipy.linalg.expm(A * dt) @ np.append(x0, u)
    P = D.plant_coefficients(p, dt)
    s, _ = D.step(P, D.PlantState(*x0), u)
    assert s.psi == pytest.approx(ref[0], abs=1e-11)
    assert s.omega == pytest.approx(ref[1], abs=1e-11)
    assert s.thrust == pytest.approx(ref[2], abs=1e-10)


@pytest.mark.parametrize("dt", [0.002, 0.02])
@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"thrust_lag": 0.0},
        {"thrust_lag": 0.0, "static_friction": 0.0114},
        {"thrust_rolloff": 10.0},
        {"thrust_lag": 0.165},
        {"thrust_lag": 0.165, "static_friction": 0.0114, "thrust_rolloff": 17.0},
    ],
    ids=["lab", "no-lag", "no-stiction", "rolloff", "lag", "lag-rolloff"],
)
def test_friction_matches_solve_ivp_with_events(dt, variant):
    p = replace(get_profile("lab").nominal, **variant)
    rng = np.random.default_rng(7)
    n = int(round(10.0 / dt))
    u = piecewise_voltages(rng, n, dt, hold=0.4, scale=30.0)
    # add stretches of small voltages around the breakaway level, where it sticks
    vth = p.static_friction / (2 * abs(p.Kyp))
    small = rng.uniform(-1.6 * vth, 1.6 * vth, size=n)
    u = np.where((np.arange(n) * dt) % 2.0 > 1.2, small, u)
    ref = simulate(p, u, dt)
    got = run(p, u, dt)
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) < 1e-6
    assert got[-1, 0] == pytest.approx(ref[-1, 0], abs=1e-6)


def test_static_friction_holds_and_breaks_away():
    p = replace(get_profile("lab").nominal, thrust_lag=0.0)
    vth = p.static_friction / (2 * abs(p.Kyp))
    hold = run(p, [0.99 * vth] * 200, 0.01, psi0=0.25)
    assert np.all(hold[:, 0] == 0.25) and np.all(hold[:, 1] == 0.0)
    move = run(p, [1.01 * vth] * 200, 0.01, psi0=0.25)
    assert move[-1, 0] > 0.25 and move[-1, 1] > 0


def test_coulomb_stops_exactly_without_chattering():
    p = get_profile("lab").nominal
    u = [24.0] * 50 + [0.0] * 400
    out = run(p, u, 0.01)
    stop = 50 + int(np.flatnonzero(out[50:, 1] == 0.0)[0])
    assert 50 < stop < 400
    tail = out[stop:]
    assert np.all(tail[:, 1] == 0.0)  # at rest, exactly, ever after
    assert np.all(tail[:, 0] == tail[0, 0])  # no creep
    assert np.all(out[50:stop, 1] > 0)  # no sign flip while coasting


def test_saturation_applied_and_reported():
    p = get_profile("ideal").nominal
    P = D.plant_coefficients(p, 0.02)
    s1, u1 = D.step(P, D.rest_state(), 100.0)
    s2, u2 = D.step(P, D.rest_state(), 24.0)
    assert u1 == 24.0 and u2 == 24.0 and s1 == s2


def test_batch_equals_single():
    rng = np.random.default_rng(1)
    lab = get_profile("lab").nominal
    plist = [sample_params(lab, rng) for _ in range(6)] + [get_profile("ideal").nominal]
    dt = 0.02
    Pb = D.plant_coefficients(plist, dt)
    n = 300
    u = rng.uniform(-20, 20, size=(n, len(plist))) * (rng.uniform(size=(n, 1)) > 0.3)
    sb = D.rest_state(np.linspace(-1, 1, len(plist)))
    singles = [run(p, u[:, i], dt, psi0=float(sb.psi[i])) for i, p in enumerate(plist)]
    for k in range(n):
        sb, _ = D.step(Pb, sb, u[k])
    for i in range(len(plist)):
        assert sb.psi[i] == pytest.approx(singles[i][-1, 0], abs=1e-12)
        assert sb.omega[i] == pytest.approx(singles[i][-1, 1], abs=1e-12)


def test_dead_zone_blocks_small_voltages():
    p = replace(get_profile("ideal").nominal, voltage_deadzone=1.0)
    out = run(p, [0.9] * 50, 0.02)
    assert np.all(out[:, 0] == 0.0)
    assert run(p, [2.0] * 50, 0.02)[-1, 0] == pytest.approx(run(get_profile("ideal").nominal, [1.0] * 50, 0.02)[-1, 0])


def test_bad_dt_rejected():
    with pytest.raises(ValueError, match="dt"):
        D.plant_coefficients(get_profile("lab").nominal, 0.0)
    with pytest.raises(ValueError, match="dt"):
        D.plant_coefficients(get_profile("lab").nominal, 0.2)


@pytest.mark.parametrize("xp", [Floats, Arrays], ids=["floats", "arrays"])
def test_phi_functions_are_stable_near_zero(xp):
    def f(x):
        return x if xp is Floats else np.array([x])

    for z in (1e-12, 1e-6, 1e-3, 0.5, -3.0):
        assert D._phi1(f(z), xp) == pytest.approx(math.expm1(z) / z, rel=1e-12)
    assert D._phi2(f(1e-9), xp) == pytest.approx(0.5, rel=1e-8)
    assert D._phi2(f(-2.0), xp) == pytest.approx((math.exp(-2.0) - 1 + 2.0) / 4.0, rel=1e-12)
    # H is continuous across a ~ lam
    assert D._H(1.0, f(1.0 + 1e-7), 0.1, xp) == pytest.approx(D._H(1.0, f(1.0 + 1e-3), 0.1, xp), rel=1e-3)


def _phi2_decimal(z: float) -> float:
    """sum z^n/(n+2)! in 50-digit decimal arithmetic: an independent reference for phi2."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 50
        d, term, total, n = Decimal(z), Decimal(1) / 2, Decimal(0), 0
        while abs(term) > Decimal(10) ** -45:
            total += term
            n += 1
            term = term * d / (n + 2)
        return float(total)


def test_phi2_series_and_direct_match_high_precision():
    # both sides of every switch between series lengths, and of the 0.1 switch to expm1
    zs = [0.0, 1e-300, 1e-12, 3e-9, -2e-5, 1e-3, -0.02, 0.049, -0.0999, 0.1, -0.1, 0.35, -2.0, 5.0]
    zs += [s * r * f for r in D._PHI2_REACH[1:] for f in (0.999, 1.001) for s in (1, -1)]
    zs = np.array(zs)
    want = np.array([_phi2_decimal(z) for z in zs])
    # the Taylor branch (|z| < 0.1) is good to rounding; the direct (expm1(z) - z)/z^2
    # loses about eps/|z| to cancellation, at most ~1.5e-15 at |z| = 0.1
    tol = np.where(np.abs(zs) < 0.1, 5e-16, 2.5e-15)
    got_scalar = np.array([D._phi2(float(z), Floats) for z in zs])
    assert np.all(np.abs(got_scalar / want - 1) < tol)
    assert np.all(np.abs(D._phi2(zs, Arrays) / want - 1) < tol)
    # a batch inside the series range takes the shorter series for its largest |z|
    small = np.abs(zs) < 0.01
    assert np.all(np.abs(D._phi2(zs[small], Arrays) / want[small] - 1) < 5e-16)


@pytest.mark.parametrize("variant", [{}, {"thrust_lag": 0.165}], ids=["no-lag", "lag"])
def test_fresh_random_voltage_every_period_matches_solve_ivp(variant):
    """The benchmark's workload: a new random voltage each period, so the yaw stops,
    sticks, breaks away and reverses within periods all the time."""
    p = replace(get_profile("lab").nominal, **variant)
    dt = 0.02
    u = np.random.default_rng(11).uniform(-24, 24, size=250)
    ref = simulate(p, u, dt, psi0=0.3)
    got = run(p, u, dt, psi0=0.3)
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) < 1e-9
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) < 1e-9
    assert np.sum(np.diff(np.sign(got[:, 1])) != 0) > 20  # it did stop and reverse, often


def test_uniform_batch_equals_single():
    """A batch of identical plants (whose event solvers share float coefficients) equals
    the float path of each plant, to a few ulp (numpy's SIMD exp/log1p may differ from
    libm's by an ulp, so never bit for bit)."""
    lab = get_profile("lab").nominal
    dt = 0.02
    n, steps = 64, 200
    Pb = D.plant_coefficients([lab] * n, dt)
    assert Pb.sub.uniform and Pb.xp is Arrays and D.plant_coefficients(lab, dt).xp is Floats
    assert isinstance(Pb.b, float) and isinstance(Pb.Fa, float)  # shared, not a column per row
    # the same plants as columns of a mixed batch (one other plant appended)
    Pm = D.plant_coefficients([lab] * n + [get_profile("ideal").nominal], dt)
    assert not Pm.sub.uniform and Pm.b.shape == (n + 1,)
    rng = np.random.default_rng(5)
    u = rng.uniform(-24, 24, size=(steps, n)) * (rng.uniform(size=(steps, n)) > 0.2)
    sb = D.rest_state(np.linspace(-1, 1, n))
    sm = D.rest_state(np.append(np.linspace(-1, 1, n), 0.0))
    for k in range(steps):
        sb, _ = D.step(Pb, sb, u[k])
        sm, _ = D.step(Pm, sm, np.append(u[k], 5.0))
    np.testing.assert_allclose(sb.psi, sm.psi[:n], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(sb.omega, sm.omega[:n], rtol=1e-12, atol=1e-13)
    for i in range(0, n, 9):
        single = run(lab, u[:, i], dt, psi0=float(np.linspace(-1, 1, n)[i]))
        # rounding differences in one period stay at the ulp level over 200 periods,
        # relative to the size of the state
        assert sb.psi[i] == pytest.approx(single[-1, 0], rel=1e-12, abs=1e-13)
        assert sb.omega[i] == pytest.approx(single[-1, 1], rel=1e-12, abs=1e-13)
