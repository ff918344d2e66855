"""The true plant: every piece of physics in the project lives in this module.

One control period of the half-quadrotor yaw axis, with the voltage held (zero-order
hold, like the DAC), for a batch of plants at once::

    u_cmd --saturation--> u --dead zone, roll-off--> u_e --first-order lag--> v
    Jy psi'' = -2 Kyp v - Dy psi' - T_f(psi', v)

``T_f`` is Coulomb friction ``Fc sign(psi')`` while the yaw moves, and static friction
while it is at rest: the yaw stays stuck while the motor torque ``|2 Kyp v|`` does not
exceed ``Fs``, and breaks away when it does.

Between friction events the system is linear with a constant input, so it is solved
in closed form (sums of exponentials, written with the numerically stable
``phi`` functions ``phi1(z) = (e^z - 1)/z`` and ``phi2(z) = (e^z - 1 - z)/z^2``); no
Euler steps.  The events themselves are located exactly:

* a moving yaw stops where ``psi'(t) = 0``.  Without thrust lag the drive is
  constant over the period and the stop time is closed form,
  ``log(1 + a tau) / a`` (:func:`_advance_no_lag`).  With lag, ``psi'(t)`` is a
  constant plus two exponentials, so it has at most one extremum, which is found in
  closed form; the first root is then bracketed and polished by safeguarded Newton
  to machine precision.  At the stop the yaw sticks if ``|2 Kyp v| <= Fs``, else
  reverses.
* a stuck yaw breaks away where the lagged voltage crosses ``Fs / |2 Kyp|``, found
  in closed form (at once, without lag).

All functions accept either Python floats (one plant; the fast path of the single
environment) or 1-D numpy arrays (a batch of plants, the vector environment), with
the same code.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .params import AeroParams, validate_dt

__all__ = [
    "PlantState",
    "Plant",
    "plant_coefficients",
    "step",
    "saturate",
    "thrust_voltage",
    "rest_state",
    "MAX_SEGMENTS",
]

#: Upper bound on friction events (stop, stick, breakaway, reversal) in one period.
MAX_SEGMENTS = 64
#: Batches with at most this many plants in an event are solved plant by plant in floats
#: (with thrust lag, where the array solver iterates; without lag its closed form is
#: cheaper, and the float path pays off only below SCALAR_NO_LAG_ROWS).
SCALAR_EVENT_ROWS = 16
SCALAR_NO_LAG_ROWS = 4

ArrayLike = float | np.ndarray


class PlantState(NamedTuple):
    """True state of one plant (floats) or of a batch (1-D arrays).

    Attributes
    ----------
    psi : float or ndarray
        Yaw angle, rad.
    omega : float or ndarray
        Yaw rate, rad/s.  Exactly 0.0 means "at rest" (static friction acts).
    thrust : float or ndarray
        Effective (lagged) thrust voltage ``v``, V.  Equals the applied voltage when
        there is no thrust lag.
    """

    psi: ArrayLike
    omega: ArrayLike
    thrust: ArrayLike


def rest_state(psi0: ArrayLike = 0.0) -> PlantState:
    """A plant at rest at yaw ``psi0`` (rad), motors off."""
    if isinstance(psi0, np.ndarray):
        z = np.zeros_like(psi0, dtype=float)
        return PlantState(psi0.astype(float), z, z.copy())
    return PlantState(float(psi0), 0.0, 0.0)


@dataclass(frozen=True)
class Plant:
    """Per-plant coefficients for one control period ``dt`` (floats or 1-D arrays).

    Build with :func:`plant_coefficients`; never by hand.
    """

    dt: float
    a: ArrayLike  # Dy / Jy, 1/s
    b: ArrayLike  # -2 Kyp / Jy, rad/s^2 per V
    lam: ArrayLike  # 1 / thrust_lag, 1/s (unused where has_lag is False)
    fc: ArrayLike  # Coulomb friction / Jy, rad/s^2
    fs: ArrayLike  # static friction / Jy, rad/s^2
    vmax: ArrayLike  # voltage limit, V
    deadzone: ArrayLike  # V
    rolloff: ArrayLike  # V (0 = linear thrust)
    has_lag: ArrayLike  # bool
    # full-period coefficients of the closed-form solution
    ea: ArrayLike  # exp(-a dt)
    Ea: ArrayLike  # int_0^dt exp(-a s) ds
    Fa: ArrayLike  # int_0^dt Ea(s) ds
    el: ArrayLike  # exp(-lam dt)
    Gb: ArrayLike  # b * G(dt)
    Hb: ArrayLike  # b * H(dt)
    # Python-level flags that select code paths
    frictionless: bool
    any_lag: bool
    all_lag: bool
    any_deadzone: bool
    any_rolloff: bool
    #: float coefficients for the event solvers where every plant of a batch is the same
    shared: _Sub | None = None


# ---------------------------------------------------------------------------
# Two backends for the same formulas: numpy for batches, math for one plant
# ---------------------------------------------------------------------------


class _ScalarOps:
    """The subset of numpy used below, on Python floats (one plant, no array overhead)."""

    inf = math.inf
    exp = staticmethod(math.exp)
    expm1 = staticmethod(math.expm1)
    log = staticmethod(math.log)
    log1p = staticmethod(math.log1p)
    abs = staticmethod(abs)
    minimum = staticmethod(min)
    maximum = staticmethod(max)
    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def where(c, a, b):
        return a if c else b

    @staticmethod
    def sign(x):
        return float((x > 0.0) - (x < 0.0))

    @staticmethod
    def not_(x) -> bool:
        return not x

    @staticmethod
    def any(x) -> bool:
        return bool(x)

    @staticmethod
    def all(x) -> bool:
        return bool(x)

    @staticmethod
    def clip(x, lo, hi):
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def div(a, b):
        return a / b if b != 0.0 else math.copysign(math.inf, a) if a != 0.0 else math.nan

    @staticmethod
    def asarray(x):
        return float(x)


class _ArrayOps:
    """numpy, with the two helpers the scalar backend needs too."""

    inf = np.inf
    exp, expm1, log, log1p, abs = np.exp, np.expm1, np.log, np.log1p, np.abs
    minimum, maximum, isfinite, where, sign, clip = np.minimum, np.maximum, np.isfinite, np.where, np.sign, np.clip
    not_ = np.logical_not

    @staticmethod
    def any(x) -> bool:
        return bool(np.any(x))

    @staticmethod
    def all(x) -> bool:
        return bool(np.all(x))

    @staticmethod
    def div(a, b):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.divide(a, b)

    @staticmethod
    def asarray(x):
        return np.asarray(x, dtype=float)


# ---------------------------------------------------------------------------
# Numerically stable building blocks (``xp`` is one of the two backends)
# ---------------------------------------------------------------------------


def _phi1(z, xp=_ArrayOps):
    """(e^z - 1)/z, with its limit 1 at z = 0."""
    if xp is _ScalarOps:  # same formula, only the branch that is needed
        return 1.0 + z / 2.0 + z * z / 6.0 if abs(z) < 1e-5 else math.expm1(z) / z
    z = np.asarray(z, dtype=float)
    small = np.abs(z) < 1e-5
    if not small.any():
        return np.expm1(z) / z
    zs = np.where(small, 1.0, z)
    return np.where(small, 1.0 + z / 2.0 + z * z / 6.0, np.expm1(zs) / zs)


def _phi2(z, xp=_ArrayOps):
    """(e^z - 1 - z)/z^2, with its limit 1/2 at z = 0."""
    if xp is _ScalarOps:
        return _phi2_series(z, abs(z)) if abs(z) < 0.1 else (math.expm1(z) - z) / (z * z)
    z = np.asarray(z, dtype=float)
    size = np.abs(z).max(initial=0.0)
    if size < 0.1:
        return _phi2_series(z, size)
    small = np.abs(z) < 0.1
    if not small.any():
        return (np.expm1(z) - z) / (z * z)
    zs = np.where(small, 1.0, z)
    return np.where(small, _phi2_series(z, 0.1), (np.expm1(zs) - zs) / (zs * zs))


#: Taylor coefficients of phi2, 1/(n+2)! for n = 0 .. 9
_PHI2_TAYLOR = tuple(1.0 / math.factorial(n + 2) for n in range(10))
#: With terms up to z^(n-1) for |z| below _PHI2_REACH[n - 1], the first omitted term,
#: |z|^n / (n+2)!, is below 1e-17 (phi2 is above 0.48 there): n = 10 covers |z| < 0.1.
_PHI2_REACH = tuple((1e-17 * math.factorial(n + 2)) ** (1.0 / n) for n in range(1, 11))


def _phi2_series(z, size):
    """phi2 by its Taylor series (Horner) for ``|z| <= size < 0.1``, with only the
    terms needed there; no cancellation."""
    n = bisect.bisect_right(_PHI2_REACH, size) + 1
    c = _PHI2_TAYLOR[:n]
    if not isinstance(z, np.ndarray):
        r = c[-1]
        for ck in c[-2::-1]:
            r = r * z + ck
        return r
    if n == 1:
        return np.full(z.shape, c[0])
    r = z * c[-1]
    r += c[-2]
    for ck in c[-3::-1]:
        r *= z
        r += ck
    return r


def _E(k, t, xp=_ArrayOps):
    """int_0^t exp(-k s) ds."""
    return t * _phi1(-k * t, xp)


def _F(k, t, xp=_ArrayOps):
    """int_0^t int_0^s exp(-k r) dr ds."""
    return t * t * _phi2(-k * t, xp)


def _EF(k, t, xp=_ArrayOps):
    """``(E(k, t), F(k, t))`` from one phi evaluation (``phi1 = 1 + z phi2``)."""
    z = -k * t
    p2 = _phi2(z, xp)
    return t * (1.0 + z * p2), t * t * p2


def _G(a, lam, t, xp=_ArrayOps):
    """int_0^t exp(-a (t - s)) exp(-lam s) ds (response of the rate to the lag mode)."""
    lo = xp.minimum(a, lam)
    gap = xp.abs(a - lam)
    return xp.exp(-lo * t) * t * _phi1(-gap * t, xp)


def _H(a, lam, t, xp=_ArrayOps):
    """int_0^t G(s) ds = (E(lam, t) - E(a, t)) / (a - lam), stable for a ~ lam."""
    gap = a - lam
    near = xp.abs(gap * t) < 1e-5
    if xp is _ScalarOps and not near:
        return (_E(lam, t, xp) - _E(a, t, xp)) / gap
    gs = xp.where(near, 1.0, gap)
    direct = (_E(lam, t, xp) - _E(a, t, xp)) / gs
    zbar = -0.5 * (a + lam) * t
    # symmetric in (a, lam): the midpoint expansion is second-order accurate
    mid = t * t * (_phi1(zbar, xp) - _phi2(zbar, xp))
    return xp.where(near, mid, direct)


def _scalar_or_array(values: dict, batched: bool) -> dict:
    if batched:
        return {k: np.asarray(v, dtype=float) for k, v in values.items()}
    return {k: float(np.asarray(v).reshape(-1)[0]) for k, v in values.items()}


def plant_coefficients(params: AeroParams | Sequence[AeroParams], dt: float) -> Plant:
    """Coefficients of one plant (float form) or a batch (array form) for period ``dt``.

    Parameters
    ----------
    params : AeroParams or sequence of AeroParams
        One plant, or one per batch member.
    dt : float
        Control period, s, in :data:`halfquad_gym.params.DT_RANGE`.

    Returns
    -------
    Plant
    """
    dt = validate_dt(dt)
    batched = not isinstance(params, AeroParams)
    plist = list(params) if batched else [params]
    if not plist:
        raise ValueError("plant_coefficients needs at least one AeroParams")
    for p in plist:
        if not isinstance(p, AeroParams):
            raise TypeError(f"expected AeroParams, got {type(p).__name__}")

    def col(fn):
        return np.array([fn(p) for p in plist], dtype=float)

    a = col(lambda p: p.Dy / p.Jy)
    b = col(lambda p: -2.0 * p.Kyp / p.Jy)
    has_lag = col(lambda p: p.thrust_lag > 0.0) > 0.5
    lag = col(lambda p: p.thrust_lag)
    # placeholder rate where there is no lag (its terms are multiplied by zero)
    lam = np.where(has_lag, 1.0 / np.where(has_lag, lag, 1.0), 1.0)
    fc = col(lambda p: p.coulomb_friction / p.Jy)
    fs = col(lambda p: p.static_friction / p.Jy)
    values = dict(
        a=a,
        b=b,
        lam=lam,
        fc=fc,
        fs=fs,
        vmax=col(lambda p: p.voltage_limit),
        deadzone=col(lambda p: p.voltage_deadzone),
        rolloff=col(lambda p: p.thrust_rolloff),
        ea=np.exp(-a * dt),
        Ea=_E(a, dt),
        Fa=_F(a, dt),
        el=np.where(has_lag, np.exp(-lam * dt), 0.0),
        Gb=np.where(has_lag, b * _G(a, lam, dt), 0.0),
        Hb=np.where(has_lag, b * _H(a, lam, dt), 0.0),
    )
    coeffs = _scalar_or_array(values, batched)
    shared = None
    if batched and all(p == plist[0] for p in plist):
        shared = _Sub(dt, *(x[0].item() for x in (a, b, lam, fc, fs, has_lag, values["Ea"], values["Fa"])))
    return Plant(
        shared=shared,
        dt=dt,
        has_lag=has_lag.copy() if batched else bool(has_lag[0]),
        frictionless=bool(np.all(fs == 0.0)),
        any_lag=bool(has_lag.any()),
        all_lag=bool(has_lag.all()),
        any_deadzone=bool(np.any(values["deadzone"] > 0.0)),
        any_rolloff=bool(np.any(values["rolloff"] > 0.0)),
        **coeffs,
    )


# ---------------------------------------------------------------------------
# Float/array generic helpers for the fast path
# ---------------------------------------------------------------------------


def _sign(x):
    if isinstance(x, np.ndarray):
        return np.sign(x)
    return float((x > 0.0) - (x < 0.0))


def saturate(u: ArrayLike, limit: ArrayLike) -> ArrayLike:
    """Clip a voltage ``u`` to ``[-limit, limit]`` (V), floats or arrays."""
    if isinstance(u, np.ndarray) or isinstance(limit, np.ndarray):
        return np.minimum(np.maximum(u, -limit), limit)
    return limit if u > limit else (-limit if u < -limit else u)


def _deadzone(u, width):
    if isinstance(u, np.ndarray) or isinstance(width, np.ndarray):
        return np.sign(u) * np.maximum(np.abs(u) - width, 0.0)
    m = abs(u) - width
    return 0.0 if m <= 0.0 else (m if u > 0 else -m)


def _rolloff(u, v0):
    """``v0 tanh(u / v0)``: thrust gain falling off at high voltage (identity where v0 = 0)."""
    if isinstance(u, np.ndarray) or isinstance(v0, np.ndarray):
        v0 = np.asarray(v0, dtype=float)
        safe = np.where(v0 > 0.0, v0, 1.0)
        return np.where(v0 > 0.0, safe * np.tanh(u / safe), u)
    return v0 * math.tanh(u / v0) if v0 > 0.0 else u


def thrust_voltage(plant: Plant, u: ArrayLike) -> ArrayLike:
    """Effective thrust voltage for an applied (saturated) voltage ``u``: dead zone, then roll-off."""
    if plant.any_deadzone:
        u = _deadzone(u, plant.deadzone)
    if plant.any_rolloff:
        u = _rolloff(u, plant.rolloff)
    return u


# ---------------------------------------------------------------------------
# One period
# ---------------------------------------------------------------------------


def step(plant: Plant, state: PlantState, u_cmd: ArrayLike) -> tuple[PlantState, ArrayLike]:
    """Advance every plant by one control period with the voltage held.

    Parameters
    ----------
    plant : Plant
        Coefficients from :func:`plant_coefficients` (float or array form).
    state : PlantState
        State at the start of the period (same form as ``plant``).
    u_cmd : float or ndarray
        Commanded voltage, V, held over the period.  Must be finite; the caller
        validates user input.

    Returns
    -------
    state : PlantState
        State at the end of the period.
    u : float or ndarray
        Voltage actually applied after saturation, V.
    """
    psi, w, v = state
    u = saturate(u_cmd, plant.vmax)
    ue = thrust_voltage(plant, u)
    if not plant.any_lag:
        if not plant.frictionless:
            return _step_without_lag(plant, psi, w, ue), u
        v = ue
    elif not plant.all_lag:
        v = np.where(plant.has_lag, v, ue)
    d = v - ue

    if plant.frictionless:
        acc = plant.b * ue
        new = PlantState(
            psi + plant.Ea * w + plant.Fa * acc + plant.Hb * d,
            plant.ea * w + plant.Ea * acc + plant.Gb * d,
            ue + plant.el * d,
        )
        return new, u

    s = _sign(w)
    fcs = plant.fc * s
    acc = plant.b * ue - fcs
    w_T = plant.ea * w + plant.Ea * acc + plant.Gb * d
    v_T = ue + plant.el * d
    psi_T = psi + plant.Ea * w + plant.Fa * acc + plant.Hb * d
    # No event in the period if the yaw keeps its direction at both ends and the rate
    # has no interior minimum (towards zero) in between: the rate's derivative
    # w' = -a w + b v - Fc s changes sign at most once.  A yaw at rest stays at rest
    # if the thrust stays inside the breakaway band; the lagged voltage moves
    # monotonically from v to ue, so checking both ends suffices.
    # Where it has such a minimum, a lower bound of s*w over the period still rules a
    # stop out: w = w0 e^{-at} + acc E(a, t) + b d G(t) with e^{-at} >= e^{-aT},
    # 0 <= E <= E(a, T) and 0 <= G <= T.
    if not isinstance(w, np.ndarray):
        if s * w > 0.0 and s * w_T > 0.0:
            if (
                not plant.any_lag
                or not (s * (plant.b * v - plant.a * w - fcs) < 0.0 and s * (plant.b * v_T - plant.a * w_T - fcs) > 0.0)
                or s * w * plant.ea + min(0.0, s * acc) * plant.Ea + min(0.0, s * plant.b * d) * plant.dt > 0.0
            ):
                return PlantState(psi_T, w_T, v_T), u
        elif w == 0.0 and abs(plant.b * ue) <= plant.fs and abs(plant.b * v) <= plant.fs:
            return PlantState(psi, 0.0, v_T), u
        return PlantState(*_advance_with_events(_subset(plant, None), psi, w, v, ue, _ScalarOps)), u

    ok = (s * w > 0.0) & (s * w_T > 0.0)
    if plant.any_lag:
        dw0 = plant.b * v - plant.a * w - fcs
        dwT = plant.b * v_T - plant.a * w_T - fcs
        lower = s * w * plant.ea + np.minimum(0.0, s * acc) * plant.Ea + np.minimum(0.0, s * plant.b * d) * plant.dt
        ok &= ~((s * dw0 < 0.0) & (s * dwT > 0.0)) | (lower > 0.0)
    held = (w == 0.0) & (np.abs(plant.b * ue) <= plant.fs) & (np.abs(plant.b * v) <= plant.fs)
    if held.any():
        psi_T = np.where(held, psi, psi_T)
        w_T = np.where(held, 0.0, w_T)
        ok |= held
    if ok.all():
        return PlantState(psi_T, w_T, v_T), u

    idx = np.flatnonzero(~ok)
    if idx.size <= SCALAR_EVENT_ROWS:  # a few rows: the float backend beats numpy's per-call cost
        for i in idx:
            sub = _subset(plant, i, item=True)
            psi_T[i], w_T[i], v_T[i] = _advance_with_events(
                sub, float(psi[i]), float(w[i]), float(v[i]), float(ue[i]), _ScalarOps
            )
        return PlantState(psi_T, w_T, v_T), u
    p, ww, vv = _advance_with_events(_subset(plant, idx), psi[idx], w[idx], v[idx], ue[idx], _ArrayOps)
    psi_T[idx], w_T[idx], v_T[idx] = p, ww, vv
    return PlantState(psi_T, w_T, v_T), u


def _step_without_lag(plant: Plant, psi, w, ue) -> PlantState:
    """One period of plants with friction and no thrust lag: the drive is constant.

    Where the yaw keeps its direction to the end of the period (the rate moves
    monotonically towards ``(b u - Fc s)/a``, so both ends decide), the full-period
    formula holds; every other plant stops or starts within the period and goes
    through :func:`_advance_no_lag`.
    """
    # Coulomb friction against the motion; its sign is arbitrary at rest, where the
    # event solver takes over anyway
    if isinstance(w, np.ndarray):
        acc = plant.b * ue - np.copysign(plant.fc, w)
    else:
        acc = plant.b * ue - math.copysign(plant.fc, w)
    w_T = plant.ea * w + plant.Ea * acc
    psi_T = psi + plant.Ea * w + plant.Fa * acc
    if not isinstance(w, np.ndarray):
        if w * w_T > 0.0:
            return PlantState(psi_T, w_T, ue)
        return PlantState(*_advance_no_lag(_subset(plant, None), psi, w, ue, acc, _ScalarOps), ue)
    event = w * w_T <= 0.0  # stops in the period, or starts at rest
    if event.any():
        i = event.nonzero()[0]
        if i.size <= SCALAR_NO_LAG_ROWS:  # the float backend beats numpy's per-call cost
            for j in i.tolist():
                sub = plant.shared or _subset(plant, j, item=True)
                psi_T[j], w_T[j] = _advance_no_lag(sub, psi[j].item(), w[j].item(), ue[j].item(), acc[j].item(),
                                                   _ScalarOps)  # fmt: skip
            return PlantState(psi_T, w_T, ue)
        sub = plant.shared or _subset(plant, i)
        psi_T[i], w_T[i] = _advance_no_lag(sub, psi[i], w[i], ue[i], acc[i], _ArrayOps)
    return PlantState(psi_T, w_T, ue)


def _advance_no_lag(P: _Sub, psi, w, ue, acc, xp):
    """Closed-form period of plants without lag that stop, stick or break away in it.

    With the drive ``b u`` constant, a yaw moving in direction ``s = sign(w)``
    decelerates with ``acc = b u - Fc s`` (``s acc < 0``) and stops once, where
    ``w e^{-a t} + acc E(a, t) = 0``::

        t* = log(1 + a tau) / a,   tau = |w| / |acc|   (tau: the undamped stop time)

    At rest (at ``t*``, or from the start, ``w = 0``, whatever ``acc``) it sticks if
    ``|b u| <= Fs`` and otherwise moves off in the direction of ``b u`` for the rest
    of the period.  Moving off, the rate grows monotonically towards
    ``(b u - Fc s')/a``, of the same sign since ``Fs >= Fc``, so there is no second
    event.

    Returns
    -------
    psi, omega at the end of the period.
    """
    tau = xp.abs(w) / (xp.abs(acc) + 1e-300)  # 0 at rest
    x = xp.maximum(P.a * tau, 1e-300)  # log1p(x)/x is 1 to rounding for x this small
    t1 = xp.minimum(tau * (xp.log1p(x) / x), P.dt)
    E1, F1 = _EF(P.a, t1, xp)
    # The rest of the period, t2 = dt - t1, from the full-period coefficients:
    # E(dt) = E(t1) + e^{-a t1} E(t2) and F(dt) = F(t1) + t2 E(t1) + e^{-a t1} F(t2),
    # with e^{-a t1} = 1 - a E(t1).  Rounding leaves absolute errors of order
    # 1e-16 E(dt) and 1e-16 F(dt); the clip keeps both >= 0, as they are.
    e1 = 1.0 - P.a * E1
    E2 = xp.maximum((P.Ea - E1) / e1, 0.0)
    F2 = xp.maximum((P.Fa - F1 - (P.dt - t1) * E1) / e1, 0.0)
    drive = P.b * ue
    breaks = xp.abs(drive) > P.fs
    acc2 = (drive - P.fc * xp.sign(drive)) * breaks  # 0: it stays stuck
    return psi + w * E1 + acc * F1 + acc2 * F2, acc2 * E2


class _Sub(NamedTuple):
    """The coefficients the event solvers use, for one plant (floats) or some rows."""

    dt: float
    a: ArrayLike
    b: ArrayLike
    lam: ArrayLike
    fc: ArrayLike
    fs: ArrayLike
    has_lag: ArrayLike
    Ea: ArrayLike
    Fa: ArrayLike


def _subset(plant: Plant, idx, item: bool = False) -> _Sub:
    """Coefficients of a float-form plant (``idx`` None), of rows ``idx`` of a batch, or
    of its row ``idx`` as floats (``item``)."""
    cols = (plant.a, plant.b, plant.lam, plant.fc, plant.fs, plant.has_lag, plant.Ea, plant.Fa)
    if idx is None:
        return _Sub(plant.dt, *cols)
    if item:
        return _Sub(plant.dt, *(x[idx].item() for x in cols))
    return _Sub(plant.dt, *(x[idx] for x in cols))


def _propagate(P: _Sub, psi, w, v, ue, c, t, xp):
    """Closed-form state after time ``t`` with constant input ``ue`` and friction accel ``c``."""
    d = v - ue
    acc = P.b * ue - c
    Ea = _E(P.a, t, xp)
    G = xp.where(P.has_lag, _G(P.a, P.lam, t, xp), 0.0)
    H = xp.where(P.has_lag, _H(P.a, P.lam, t, xp), 0.0)
    psi_t = psi + w * Ea + acc * _F(P.a, t, xp) + P.b * d * H
    w_t = w * xp.exp(-P.a * t) + acc * Ea + P.b * d * G
    v_t = ue + d * xp.where(P.has_lag, xp.exp(-P.lam * t), 0.0)
    return psi_t, w_t, v_t


def _rate(P: _Sub, w, v, ue, c, t, xp):
    """Yaw rate after time ``t`` and its time derivative (from the ODE); the rate part of
    :func:`_propagate`, without the angle."""
    d = v - ue
    G = xp.where(P.has_lag, _G(P.a, P.lam, t, xp), 0.0)
    w_t = w * xp.exp(-P.a * t) + (P.b * ue - c) * _E(P.a, t, xp) + P.b * d * G
    v_t = ue + d * xp.where(P.has_lag, xp.exp(-P.lam * t), 0.0)
    return w_t, -P.a * w_t + P.b * v_t - c


def _extremum_time(P: _Sub, w, v, ue, c, xp):
    """Time of the rate's single extremum, or +inf where it has none for t > 0.

    ``w'(t) = w'(0) e^{-at} - b lam (v0 - u) G(t)``; its zero solves
    ``e^{(a - lam) t} = 1 + (a - lam) R`` with ``R = w'(0) / (b lam (v0 - u))``.
    """
    dw0 = -P.a * w + P.b * v - c
    den = P.b * P.lam * (v - ue)
    valid = P.has_lag & (den != 0.0)
    R = xp.where(valid, dw0 / xp.where(den == 0.0, 1.0, den), -1.0)
    x = (P.a - P.lam) * R
    valid = valid & (R > 0.0) & (x > -1.0)
    xs = xp.where(valid, x, 0.0)
    small = xp.abs(xs) < 1e-8
    ratio = xp.where(small, 1.0 - xs / 2.0, xp.log1p(xs) / xp.where(small, 1.0, xs))
    return xp.where(valid, R * ratio, xp.inf)


def _stop_time(P: _Sub, s, w, v, ue, t_max, xp):
    """First time in (0, t_max] at which a yaw moving in direction ``s`` stops (+inf if none)."""
    c = P.fc * s
    t_e = _extremum_time(P, w, v, ue, c, xp)
    interior = (t_e > 0.0) & (t_e < t_max)
    t_e = xp.where(interior, t_e, 0.0)
    w_e, _ = _rate(P, w, v, ue, c, t_e, xp)
    w_end, _ = _rate(P, w, v, ue, c, t_max, xp)
    in_first = interior & (s * w_e <= 0.0)
    in_second = xp.not_(in_first) & (s * w_end <= 0.0)
    # A yaw that has just broken away starts at rest with s*w'(0) >= 0 and |v| growing,
    # so s*w rises from 0: a zero "extremum" there is its minimum at t = 0 (rounding can
    # put it a hair later), never a stop.
    from_rest = (w == 0.0) & (s * (-P.a * w + P.b * v - c) <= 0.0)
    found = (in_first | in_second) & xp.not_(from_rest)
    if not xp.any(found):
        return xp.where(found, 0.0, xp.inf)
    lo = xp.where(in_first, 0.0, t_e)
    hi = xp.where(in_first, t_e, t_max)
    f_lo = xp.where(in_first | xp.not_(interior), s * w, s * w_e)
    f_hi = xp.where(in_first, s * w_e, s * w_end)
    # size of the terms of w(t): the rounding level of the root's residual
    scale = xp.abs(w) + (xp.abs(P.b * ue) + P.fc) * t_max + xp.abs(P.b * (v - ue)) * t_max
    if xp is _ScalarOps:
        return _newton(P, s, w, v, ue, c, lo, hi, f_lo, f_hi, scale, t_max, xp) if found else math.inf
    root = np.full(np.shape(w), np.inf)
    i = np.flatnonzero(found)
    sub = _Sub(P.dt, *(x[i] for x in P[1:]))
    args = (s, w, v, ue, c, lo, hi, f_lo, f_hi, scale, t_max)
    root[i] = _newton(sub, *(x[i] for x in args), xp)
    return root


def _newton(P: _Sub, s, w, v, ue, c, lo, hi, f_lo, f_hi, scale, t_max, xp):
    """Root of ``s*w`` in a monotone bracket ``[lo, hi]`` with ``f_lo >= 0 >= f_hi``.

    Starts from the secant (regula falsi) point and polishes with Newton, falling
    back to bisection whenever a step leaves the bracket.  A row stops when its
    residual reaches the rounding level of the rate's terms, its Newton step falls
    below 1e-9 of the period (quadratic convergence: the step taken leaves an error
    of order 1e-18 of the period) or its bracket below 1e-14; converged rows leave
    the batch.
    """
    batched = xp is _ArrayOps
    if batched:
        out = hi.copy()
        rows = np.arange(np.size(hi))
    den = f_lo - f_hi
    x = xp.where(den > 0.0, lo + (hi - lo) * xp.div(f_lo, xp.where(den > 0.0, den, 1.0)), hi)
    for _ in range(100):
        f, fp = _rate(P, w, v, ue, c, x, xp)
        f, fp = s * f, s * fp
        lo = xp.where(f > 0.0, x, lo)
        hi = xp.where(f > 0.0, hi, x)
        xn = x - xp.div(f, fp)
        bad = xp.not_(xp.isfinite(xn)) | (xn < lo) | (xn > hi)
        xn = xp.where(bad, 0.5 * (lo + hi), xn)
        # a Newton step of 1e-9 of the period leaves an error of order its square
        done = (xp.abs(f) <= 4e-16 * scale) | (xp.abs(xn - x) <= 1e-9 * t_max) | (hi - lo <= 1e-14 * t_max)
        x = xp.where(xp.abs(f) <= 4e-16 * scale, x, xn)
        if not batched:
            if done:
                return xp.clip(x, 0.0, t_max)
            continue
        if done.any():
            out[rows[done]] = np.clip(x[done], 0.0, t_max[done])
            keep = ~done
            if not keep.any():
                return out
            rows = rows[keep]
            P = _Sub(P.dt, *(y[keep] for y in P[1:]))
            s, w, v, ue, c, lo, hi, t_max, x, scale = (y[keep] for y in (s, w, v, ue, c, lo, hi, t_max, x, scale))
    raise RuntimeError("friction event root search did not converge")


def _breakaway_time(P: _Sub, v, ue, xp):
    """Time at which a stuck yaw's lagged voltage first exceeds the breakaway level."""
    vth = P.fs / xp.abs(P.b)
    crosses = P.has_lag & (xp.abs(ue) > vth)
    target = xp.sign(ue) * vth
    den = xp.where(crosses, v - ue, 1.0)
    ratio = xp.where(crosses, (target - ue) / xp.where(den == 0.0, 1.0, den), 1.0)
    ok = crosses & (ratio > 0.0) & (ratio <= 1.0)
    t = -xp.log(xp.where(ok, ratio, 1.0)) / P.lam
    return xp.where(ok, t, xp.inf)


def _advance_with_events(P: _Sub, psi, w, v, ue, xp):
    """Advance plants across one period, segment by segment, event by event.

    Each pass moves every remaining plant to its next event (stop, breakaway) or to
    the end of the period; plants that reach the end drop out of the batch.
    """
    batched = xp is _ArrayOps
    if batched:
        out = [psi.astype(float), w.astype(float), v.astype(float)]
        rows = np.arange(psi.size)
    t_rem = P.dt + 0.0 * psi
    forced = 0.0 * psi  # direction imposed by a breakaway at the segment start
    for _ in range(MAX_SEGMENTS):
        drive = P.b * v
        breaks = xp.where(xp.abs(drive) > P.fs, xp.sign(drive), 0.0)
        s = xp.where(w == 0.0, xp.where(forced != 0.0, forced, breaks), xp.sign(w))
        stuck = s == 0.0
        if batched:  # each row needs only one of the two event searches
            t_ev = np.full(psi.shape, np.inf)
            i_st, i_mv = np.flatnonzero(stuck), np.flatnonzero(~stuck)
            if i_st.size:
                Ps = _Sub(P.dt, *(x[i_st] for x in P[1:]))
                t_ev[i_st] = _breakaway_time(Ps, v[i_st], ue[i_st], xp)
            if i_mv.size:
                Pm = _Sub(P.dt, *(x[i_mv] for x in P[1:]))
                t_ev[i_mv] = _stop_time(Pm, s[i_mv], w[i_mv], v[i_mv], ue[i_mv], t_rem[i_mv], xp)
        elif stuck:
            t_ev = _breakaway_time(P, v, ue, xp)
        else:
            t_ev = _stop_time(P, s, w, v, ue, t_rem, xp)
        hit = t_ev <= t_rem
        seg = xp.minimum(t_ev, t_rem)
        p1, w1, v1 = _propagate(P, psi, w, v, ue, P.fc * s, seg, xp)
        psi = xp.where(stuck, psi, p1)
        w = xp.where(stuck | hit, 0.0, w1)
        v = v1
        forced = xp.where(hit & stuck, xp.sign(P.b * ue), 0.0)
        t_rem = xp.where(hit, t_rem - seg, 0.0)
        if not batched:
            if t_rem <= 0.0:
                return psi, w, v
            continue
        live = t_rem > 0.0
        if not live.all():
            fin = ~live
            for o, x in zip(out, (psi, w, v), strict=True):
                o[rows[fin]] = x[fin]
            if not live.any():
                return tuple(out)
            rows = rows[live]
            P = _Sub(P.dt, *(x[live] for x in P[1:]))
            psi, w, v, ue, t_rem, forced = (x[live] for x in (psi, w, v, ue, t_rem, forced))
    raise RuntimeError(
        f"more than {MAX_SEGMENTS} friction events in one period of {P.dt} s; check the friction and lag parameters"
    )
