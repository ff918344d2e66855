"""The true plant: every piece of physics in the project lives in this module.

One control period of the half-quadrotor yaw axis, with the voltage held (zero-order
hold, like the DAC), for a batch of plants at once:

    u_cmd --saturation--> u --dead zone, roll-off--> u_e --first-order lag--> v
    Jy psi'' = -2 Kyp v - Dy psi' - T_f(psi', v) + T_d

``T_d`` is an external torque (:mod:`halfquad_gym.disturbances`), held over the period
like the voltage.  It enters exactly as the voltage ``-T_d / (2 Kyp)`` added to the thrust
voltage *after* its lag, so every closed form below holds with the thrust voltage shifted
by that constant (:func:`step`).  An angular impulse changes the rate at once (:func:`kick`).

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

Every formula is written once, against a backend (:mod:`halfquad_gym.backend`): floats
for one plant, numpy arrays for a batch, ``jax.numpy`` under ``jit``.  One
:class:`~halfquad_gym.params.AeroParams` gives :func:`plant_coefficients`'s float form, a
sequence of them its array form, which the JAX env moves onto its backend.  They agree
to a few ulp.  :func:`period` is every simulator's control period.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from .backend import Arrays, Backend, Floats, backend_of
from .params import AeroParams, validate_dt

__all__ = [
    "PlantState",
    "Coefficients",
    "plant_coefficients",
    "step",
    "saturate",
    "thrust_voltage",
    "rest_state",
    "kick",
    "period",
    "MAX_SEGMENTS",
    "COLUMNS",
]

#: Upper bound on friction events (stop, stick, breakaway, reversal) in one period.
MAX_SEGMENTS = 64
#: Batches with at most this many plants in an event are solved plant by plant in floats
#: (with thrust lag, where the array solver iterates; without lag its closed form is
#: cheaper, and the float path pays off only below SCALAR_NO_LAG_ROWS).
SCALAR_EVENT_ROWS = 16
SCALAR_NO_LAG_ROWS = 4

ArrayLike = Any  # float (one plant) or 1-D ndarray (a batch)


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
    """A plant at rest at yaw ``psi0`` (rad), motors off: floats, or arrays for an array ``psi0``."""
    xp = backend_of(psi0)
    psi = xp.copy(psi0) if xp is Arrays else float(psi0)
    return PlantState(psi, xp.zeros_like(psi), xp.zeros_like(psi))


class _Sub(NamedTuple):
    """The coefficients the event solvers use: one plant (floats), or some rows of a batch.

    ``uniform`` marks floats shared by every row of a batch of identical plants; taking
    rows of it returns it unchanged.
    """

    dt: float
    a: ArrayLike
    b: ArrayLike
    lam: ArrayLike
    fc: ArrayLike
    fs: ArrayLike
    has_lag: ArrayLike
    Ea: ArrayLike
    Fa: ArrayLike
    uniform: bool = False

    def take(self, i: Any) -> _Sub:
        """Rows ``i`` (an index or mask array) as arrays."""
        if self.uniform:
            return self
        return _Sub(self.dt, *(x[i] for x in self[1:9]))

    def row(self, j: int) -> _Sub:
        """Row ``j`` as floats."""
        if self.uniform:
            return self
        return _Sub(self.dt, *(x[j].item() for x in self[1:9]))


@dataclass(frozen=True)
class Coefficients:
    """Per-plant coefficients for one control period ``dt``: floats for one plant or a
    batch of identical plants, 1-D arrays for a batch of different ones.

    Build with :func:`plant_coefficients`; never by hand.
    """

    dt: float
    xp: Backend  # Floats (one plant), Arrays (a batch) or backend_jax.Jax (under jit)
    a: ArrayLike  # Dy / Jy, 1/s
    b: ArrayLike  # -2 Kyp / Jy, rad/s^2 per V
    lam: ArrayLike  # 1 / thrust_lag, 1/s (unused where has_lag is False)
    fc: ArrayLike  # Coulomb friction / Jy, rad/s^2
    fs: ArrayLike  # static friction / Jy, rad/s^2
    vmax: ArrayLike  # voltage limit, V
    deadzone: ArrayLike  # V
    rolloff: ArrayLike  # V (0 = linear thrust)
    has_lag: ArrayLike  # bool
    volts_per_torque: ArrayLike  # -1 / (2 Kyp), V per N m: the voltage of an external torque
    inv_jy: ArrayLike  # 1 / Jy, 1/(kg m^2): the rate change per unit angular impulse
    # full-period coefficients of the closed-form solution
    ea: ArrayLike  # exp(-a dt)
    Ea: ArrayLike  # int_0^dt exp(-a s) ds
    Fa: ArrayLike  # int_0^dt Ea(s) ds
    el: ArrayLike  # exp(-lam dt)
    Gb: ArrayLike  # b * G(dt)
    Hb: ArrayLike  # b * H(dt)
    #: the coefficients of the event solvers (floats where every plant of a batch is the same)
    sub: _Sub
    # Python-level flags that select code paths
    frictionless: bool
    any_lag: bool
    all_lag: bool
    any_deadzone: bool
    any_rolloff: bool

    @property
    def uniform(self) -> bool:
        """Whether every plant shares the same coefficients (floats, not per-plant columns)."""
        return self.xp is Floats or self.sub.uniform

    def columns(self) -> dict[str, ArrayLike]:
        """The per-plant coefficients by name (:data:`COLUMNS`)."""
        return {k: getattr(self, k) for k in COLUMNS}

    def with_columns(self, columns: dict[str, ArrayLike], xp: Backend) -> Coefficients:
        """These coefficients with the per-plant ``columns`` replaced (e.g. gathered rows), on backend ``xp``."""
        return replace(self, xp=xp, sub=_Sub(self.dt, *(columns[k] for k in _SOLVER)), **columns)


#: the per-plant fields of :class:`Coefficients`, and those of them the event solvers read (``_Sub``'s order)
COLUMNS = tuple("a b lam fc fs has_lag volts_per_torque inv_jy vmax deadzone rolloff ea Ea Fa el Gb Hb".split())
_SOLVER = ("a", "b", "lam", "fc", "fs", "has_lag", "Ea", "Fa")


# --- Numerically stable building blocks (``xp`` is the backend) ---


def _phi1(z: ArrayLike, xp: Backend) -> ArrayLike:
    """(e^z - 1)/z, with its limit 1 at z = 0."""
    small = xp.abs(z) < 1e-5
    if not xp.any(small):
        return xp.expm1(z) / z
    zs = xp.where(small, 1.0, z)
    return xp.where(small, 1.0 + z / 2.0 + z * z / 6.0, xp.expm1(zs) / zs)


def _phi2(z: ArrayLike, xp: Backend) -> ArrayLike:
    """(e^z - 1 - z)/z^2, with its limit 1/2 at z = 0."""
    size = xp.max_abs(z)
    if size < 0.1:
        return _phi2_series(z, size)
    small = xp.abs(z) < 0.1
    if not xp.any(small):
        return (xp.expm1(z) - z) / (z * z)
    zs = xp.where(small, 1.0, z)
    return xp.where(small, _phi2_series(z, 0.1), (xp.expm1(zs) - zs) / (zs * zs))


#: Taylor coefficients of phi2, 1/(n+2)! for n = 0 .. 9
_PHI2_TAYLOR = tuple(1.0 / math.factorial(n + 2) for n in range(10))
#: With terms up to z^(n-1) for |z| below _PHI2_REACH[n - 1], the first omitted term,
#: |z|^n / (n+2)!, is below 1e-17 (phi2 is above 0.48 there): n = 10 covers |z| < 0.1.
_PHI2_REACH = tuple((1e-17 * math.factorial(n + 2)) ** (1.0 / n) for n in range(1, 11))


def _phi2_series(z: ArrayLike, size: float) -> ArrayLike:
    """phi2 by its Taylor series (Horner) for ``|z| <= size < 0.1``, with only the
    terms needed there; no cancellation."""
    c = _PHI2_TAYLOR[: bisect.bisect_right(_PHI2_REACH, size) + 1]
    r: ArrayLike = c[-1]
    for ck in c[-2::-1]:
        r = r * z + ck
    return r


def _E(k: ArrayLike, t: ArrayLike, xp: Backend) -> ArrayLike:
    """int_0^t exp(-k s) ds."""
    return t * _phi1(-k * t, xp)


def _F(k: ArrayLike, t: ArrayLike, xp: Backend) -> ArrayLike:
    """int_0^t int_0^s exp(-k r) dr ds."""
    return t * t * _phi2(-k * t, xp)


def _EF(k: ArrayLike, t: ArrayLike, xp: Backend) -> tuple[ArrayLike, ArrayLike]:
    """``(E(k, t), F(k, t))`` from one phi evaluation (``phi1 = 1 + z phi2``)."""
    z = -k * t
    p2 = _phi2(z, xp)
    return t * (1.0 + z * p2), t * t * p2


def _G(a: ArrayLike, lam: ArrayLike, t: ArrayLike, xp: Backend) -> ArrayLike:
    """int_0^t exp(-a (t - s)) exp(-lam s) ds (response of the rate to the lag mode)."""
    lo = xp.minimum(a, lam)
    gap = xp.abs(a - lam)
    return xp.exp(-lo * t) * t * _phi1(-gap * t, xp)


def _H(a: ArrayLike, lam: ArrayLike, t: ArrayLike, xp: Backend) -> ArrayLike:
    """int_0^t G(s) ds = (E(lam, t) - E(a, t)) / (a - lam), stable for a ~ lam."""
    gap = a - lam
    near = xp.abs(gap * t) < 1e-5
    gs = xp.where(near, 1.0, gap)
    direct = (_E(lam, t, xp) - _E(a, t, xp)) / gs
    zbar = -0.5 * (a + lam) * t
    # symmetric in (a, lam): the midpoint expansion is second-order accurate
    mid = t * t * (_phi1(zbar, xp) - _phi2(zbar, xp))
    return xp.where(near, mid, direct)


def plant_coefficients(params: AeroParams | Sequence[AeroParams], dt: float) -> Coefficients:
    """Coefficients of one plant (float form) or a batch (array form) for period ``dt``.

    Parameters
    ----------
    params : AeroParams or sequence of AeroParams
        One plant, or one per batch member.
    dt : float
        Control period, s, in :data:`halfquad_gym.params.DT_RANGE`.

    Returns
    -------
    Coefficients
    """
    dt = validate_dt(dt)
    batched = not isinstance(params, AeroParams)
    plist = list(params) if not isinstance(params, AeroParams) else [params]
    if not plist:
        raise ValueError("plant_coefficients needs at least one AeroParams")
    for p in plist:
        if not isinstance(p, AeroParams):
            raise TypeError(f"expected AeroParams, got {type(p).__name__}")

    def col(fn: Any) -> np.ndarray:
        return np.array([fn(p) for p in plist], dtype=float)

    a = col(lambda p: p.Dy / p.Jy)
    b = col(lambda p: -2.0 * p.Kyp / p.Jy)
    has_lag = col(lambda p: p.thrust_lag > 0.0) > 0.5
    lag = col(lambda p: p.thrust_lag)
    # placeholder rate where there is no lag (its terms are multiplied by zero)
    lam = np.where(has_lag, 1.0 / np.where(has_lag, lag, 1.0), 1.0)
    xp = Arrays
    values: dict[str, Any] = dict(
        a=a,
        b=b,
        lam=lam,
        fc=col(lambda p: p.coulomb_friction / p.Jy),
        fs=col(lambda p: p.static_friction / p.Jy),
        has_lag=has_lag,
        volts_per_torque=col(lambda p: -0.5 / p.Kyp),
        inv_jy=col(lambda p: 1.0 / p.Jy),
        vmax=col(lambda p: p.voltage_limit),
        deadzone=col(lambda p: p.voltage_deadzone),
        rolloff=col(lambda p: p.thrust_rolloff),
        ea=np.exp(-a * dt),
        Ea=_E(a, dt, xp),
        Fa=_F(a, dt, xp),
        el=np.where(has_lag, np.exp(-lam * dt), 0.0),
        Gb=np.where(has_lag, b * _G(a, lam, dt, xp), 0.0),
        Hb=np.where(has_lag, b * _H(a, lam, dt, xp), 0.0),
    )
    # a one-term series (phi2 of z = 0, for Dy = 0) is a float: every column is an array
    values = {k: v if np.shape(v) == a.shape else np.full(a.shape, v) for k, v in values.items()}
    flags = dict(
        frictionless=bool(np.all(values["fs"] == 0.0)),
        any_lag=bool(has_lag.any()),
        all_lag=bool(has_lag.all()),
        any_deadzone=bool(np.any(values["deadzone"] > 0.0)),
        any_rolloff=bool(np.any(values["rolloff"] > 0.0)),
    )
    first = {k: v[0].item() for k, v in values.items()}
    if not batched:
        return Coefficients(dt=dt, xp=Floats, sub=_Sub(dt, *(first[k] for k in _SOLVER)), **first, **flags)
    if all(p == plist[0] for p in plist):
        # identical plants share floats, which broadcast against the state arrays: the
        # same products as a column of equal values, without reading the column
        sub = _Sub(dt, *(first[k] for k in _SOLVER))._replace(uniform=True)
        return Coefficients(dt=dt, xp=Arrays, sub=sub, **first, **flags)
    sub = _Sub(dt, *(values[k] for k in _SOLVER))
    return Coefficients(dt=dt, xp=Arrays, sub=sub, **values, **flags)


# --- The thrust path ---


def _saturate(u: ArrayLike, limit: ArrayLike, xp: Backend) -> ArrayLike:
    return xp.minimum(xp.maximum(u, -limit), limit)


def saturate(u: ArrayLike, limit: ArrayLike) -> ArrayLike:
    """Clip a voltage ``u`` to ``[-limit, limit]`` (V), floats or arrays."""
    return _saturate(u, limit, backend_of(u, limit))


def _deadzone(u: ArrayLike, width: ArrayLike, xp: Backend) -> ArrayLike:
    return xp.sign(u) * xp.maximum(xp.abs(u) - width, 0.0)


def _rolloff(u: ArrayLike, v0: ArrayLike, xp: Backend) -> ArrayLike:
    """``v0 tanh(u / v0)``: thrust gain falling off at high voltage (identity where v0 = 0)."""
    on = v0 > 0.0
    safe = xp.where(on, v0, 1.0)
    return xp.where(on, safe * xp.tanh(u / safe), u)


def thrust_voltage(coef: Coefficients, u: ArrayLike) -> ArrayLike:
    """Effective thrust voltage for an applied (saturated) voltage ``u``: dead zone, then roll-off."""
    if coef.any_deadzone:
        u = _deadzone(u, coef.deadzone, coef.xp)
    if coef.any_rolloff:
        u = _rolloff(u, coef.rolloff, coef.xp)
    return u


# --- One period ---


def step(
    coef: Coefficients, state: PlantState, u_cmd: ArrayLike, torque: ArrayLike | None = None
) -> tuple[PlantState, ArrayLike]:
    """Advance every plant by one control period with the voltage (and any disturbance torque) held.

    Parameters
    ----------
    coef : Coefficients
        From :func:`plant_coefficients` (float or array form).
    state : PlantState
        State at the start of the period (same form as ``coef``).
    u_cmd : float or ndarray
        Commanded voltage, V, held over the period.  Must be finite; the caller
        validates user input.
    torque : float or ndarray, optional
        External torque about the yaw axis, N m, held over the period (positive turns
        the yaw positive).  ``None`` (or 0) for none.

    Returns
    -------
    state : PlantState
        State at the end of the period.
    u : float or ndarray
        Voltage actually applied after saturation, V.
    """
    xp = coef.xp
    u = _saturate(u_cmd, coef.vmax, xp)
    ue = thrust_voltage(coef, u)
    if torque is None or not xp.any(torque != 0.0):
        return _advance(coef, state, ue), u
    # the torque as a constant voltage behind the lag: b (v + shift) = b v + T_d / Jy, and
    # the lagged voltage relaxes to ue + shift as v does to ue
    shift = torque * coef.volts_per_torque
    psi, w, v = _advance(coef, PlantState(state.psi, state.omega, state.thrust + shift), ue + shift)
    return PlantState(psi, w, v - shift), u


def kick(coef: Coefficients, state: PlantState, impulse: ArrayLike) -> PlantState:
    """The state right after an angular impulse ``impulse`` (N m s) about the yaw axis.

    The rate changes at once by ``impulse / Jy``; the yaw and the thrust do not.  A yaw
    at rest that is kicked moves off (its rate is no longer exactly 0).
    """
    return PlantState(state.psi, state.omega + impulse * coef.inv_jy, state.thrust)


def period(
    coef: Coefficients, state: PlantState, u_cmd: ArrayLike, impulse: ArrayLike | None = None, torque: Any = None
) -> tuple[PlantState, ArrayLike]:
    """Every simulator's period: the kick of ``impulse`` (N m s) at its start, then :func:`step` with
    ``u_cmd`` and ``torque`` held (a :class:`~halfquad_gym.disturbances.DisturbanceTrace`'s first sample)."""
    if impulse is not None and coef.xp.any(impulse != 0.0):
        state = kick(coef, state, impulse)
    return step(coef, state, u_cmd, torque=torque)


def _advance(coef: Coefficients, state: PlantState, ue: ArrayLike) -> PlantState:
    """One period from ``state`` with the thrust path's output ``ue`` (V) held."""
    xp = coef.xp
    psi, w, v = state
    if not coef.any_lag:
        if not coef.frictionless:
            return _step_without_lag(coef, psi, w, ue)
        v = ue
    elif not coef.all_lag:
        v = xp.where(coef.has_lag, v, ue)
    d = v - ue
    if coef.frictionless:
        acc = coef.b * ue
        return PlantState(
            psi + coef.Ea * w + coef.Fa * acc + coef.Hb * d,
            coef.ea * w + coef.Ea * acc + coef.Gb * d,
            ue + coef.el * d,
        )

    # friction with thrust lag (in some rows at least)
    s = xp.sign(w)
    fcs = coef.fc * s
    acc = coef.b * ue - fcs
    w_T = coef.ea * w + coef.Ea * acc + coef.Gb * d
    v_T = ue + coef.el * d
    psi_T = psi + coef.Ea * w + coef.Fa * acc + coef.Hb * d
    # No event in the period if the yaw keeps its direction at both ends and the rate
    # has no interior minimum (towards zero) in between: the rate's derivative
    # w' = -a w + b v - Fc s changes sign at most once.  Where it has such a minimum, a
    # lower bound of s*w over the period still rules a stop out:
    # w = w0 e^{-at} + acc E(a, t) + b d G(t) with e^{-at} >= e^{-aT}, 0 <= E <= E(a, T)
    # and 0 <= G <= T.
    dw0 = coef.b * v - coef.a * w - fcs
    dwT = coef.b * v_T - coef.a * w_T - fcs
    lower = s * w * coef.ea + xp.minimum(0.0, s * acc) * coef.Ea + xp.minimum(0.0, s * coef.b * d) * coef.dt
    ok = (s * w > 0.0) & (s * w_T > 0.0) & ((s * dw0 >= 0.0) | (s * dwT <= 0.0) | (lower > 0.0))
    # A yaw at rest stays at rest if the thrust stays inside the breakaway band; the
    # lagged voltage moves monotonically from v to ue, so checking both ends suffices.
    held = (w == 0.0) & (xp.abs(coef.b * ue) <= coef.fs) & (xp.abs(coef.b * v) <= coef.fs)
    if xp.any(held):
        psi_T = xp.where(held, psi, psi_T)
        w_T = xp.where(held, 0.0, w_T)
        ok = ok | held
    if xp.all(ok):
        return PlantState(psi_T, w_T, v_T)
    new = xp.patch(xp.not_(ok), _advance_with_events, coef.sub, (psi, w, v, ue), (psi_T, w_T, v_T), SCALAR_EVENT_ROWS)
    return PlantState(*new)


def _step_without_lag(coef: Coefficients, psi: ArrayLike, w: ArrayLike, ue: ArrayLike) -> PlantState:
    """One period of plants with friction and no thrust lag: the drive is constant.

    Where the yaw keeps its direction to the end of the period (the rate moves
    monotonically towards ``(b u - Fc s)/a``, so both ends decide), the full-period
    formula holds; every other plant stops or starts within the period and goes
    through :func:`_advance_no_lag`.
    """
    xp = coef.xp
    # Coulomb friction against the motion; its sign is arbitrary at rest, where the
    # event solver takes over anyway
    acc = coef.b * ue - xp.copysign(coef.fc, w)
    w_T = coef.ea * w + coef.Ea * acc
    psi_T = psi + coef.Ea * w + coef.Fa * acc
    event = w * w_T <= 0.0  # stops in the period, or starts at rest
    if xp.any(event):
        psi_T, w_T = xp.patch(event, _advance_no_lag, coef.sub, (psi, w, ue, acc), (psi_T, w_T), SCALAR_NO_LAG_ROWS)
    return PlantState(psi_T, w_T, ue)


def _advance_no_lag(
    P: _Sub, psi: ArrayLike, w: ArrayLike, ue: ArrayLike, acc: ArrayLike, xp: Backend
) -> tuple[ArrayLike, ArrayLike]:
    """Closed-form period of plants without lag that stop, stick or break away in it.

    With the drive ``b u`` constant, a yaw moving in direction ``s = sign(w)``
    decelerates with ``acc = b u - Fc s`` (``s acc < 0``) and stops once, where
    ``w e^{-a t} + acc E(a, t) = 0``:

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


def _propagate(
    P: _Sub, psi: ArrayLike, w: ArrayLike, v: ArrayLike, ue: ArrayLike, c: ArrayLike, t: ArrayLike, xp: Backend
) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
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


def _rate(
    P: _Sub, w: ArrayLike, v: ArrayLike, ue: ArrayLike, c: ArrayLike, t: ArrayLike, xp: Backend
) -> tuple[ArrayLike, ArrayLike]:
    """Yaw rate after time ``t`` and its time derivative (from the ODE); the rate part of
    :func:`_propagate`, without the angle."""
    d = v - ue
    G = xp.where(P.has_lag, _G(P.a, P.lam, t, xp), 0.0)
    w_t = w * xp.exp(-P.a * t) + (P.b * ue - c) * _E(P.a, t, xp) + P.b * d * G
    v_t = ue + d * xp.where(P.has_lag, xp.exp(-P.lam * t), 0.0)
    return w_t, -P.a * w_t + P.b * v_t - c


def _extremum_time(P: _Sub, w: ArrayLike, v: ArrayLike, ue: ArrayLike, c: ArrayLike, xp: Backend) -> ArrayLike:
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


def _stop_time(
    P: _Sub, s: ArrayLike, w: ArrayLike, v: ArrayLike, ue: ArrayLike, t_max: ArrayLike, xp: Backend
) -> ArrayLike:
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
    # an empty bracket where no stop is sought: done at once on a backend that runs every row
    lo = xp.where(found, lo, hi)
    return xp.on_rows(found, _newton, P, (s, w, v, ue, c, lo, hi, f_lo, f_hi, scale, t_max), xp.inf)


def _newton(P: _Sub, *args: Any) -> ArrayLike:
    """Root of ``s*w`` in a monotone bracket ``[lo, hi]`` with ``f_lo >= 0 >= f_hi``.

    Starts from the secant (regula falsi) point and polishes with Newton, falling
    back to bisection whenever a step leaves the bracket.  A row stops when its
    residual reaches the rounding level of the rate's terms, its Newton step falls
    below 1e-9 of the period (quadratic convergence: the step taken leaves an error
    of order 1e-18 of the period) or its bracket below 1e-14; converged rows are
    done (:meth:`~halfquad_gym.backend.Arrays.solve`).  ``args`` are ``s, w, v, ue, c, lo, hi, f_lo, f_hi,
    scale, t_max`` and the backend, as :func:`_stop_time` passes them.
    """
    s, w, v, ue, c, lo, hi, f_lo, f_hi, scale, t_max, xp = args
    den = f_lo - f_hi
    x = xp.where(den > 0.0, lo + (hi - lo) * xp.div(f_lo, xp.where(den > 0.0, den, 1.0)), hi)
    (t,) = xp.solve(
        _newton_pass, P, (s, w, v, ue, c, scale, t_max), (lo, hi, x), 100, "friction event root search did not converge"
    )
    return t


def _newton_pass(P: _Sub, args: tuple, state: tuple, xp: Backend) -> tuple[tuple, ArrayLike, tuple]:
    """One pass of :func:`_newton`: the new bracket and iterate, which rows are done, and their root."""
    s, w, v, ue, c, scale, t_max = args
    lo, hi, x = state
    f, fp = _rate(P, w, v, ue, c, x, xp)
    f, fp = s * f, s * fp
    lo = xp.where(f > 0.0, x, lo)
    hi = xp.where(f > 0.0, hi, x)
    xn = x - xp.div(f, fp)
    bad = xp.not_(xp.isfinite(xn)) | (xn < lo) | (xn > hi)
    xn = xp.where(bad, 0.5 * (lo + hi), xn)
    # a Newton step of 1e-9 of the period leaves an error of order its square
    converged = xp.abs(f) <= 4e-16 * scale
    done = converged | (xp.abs(xn - x) <= 1e-9 * t_max) | (hi - lo <= 1e-14 * t_max)
    x = xp.where(converged, x, xn)
    return (lo, hi, x), done, (xp.clip(x, 0.0, t_max),)


def _breakaway_time(P: _Sub, v: ArrayLike, ue: ArrayLike, xp: Backend) -> ArrayLike:
    """Time at which a stuck yaw's lagged voltage first exceeds the breakaway level."""
    vth = P.fs / xp.abs(P.b)
    crosses = P.has_lag & (xp.abs(ue) > vth)
    target = xp.sign(ue) * vth
    den = xp.where(crosses, v - ue, 1.0)
    ratio = xp.where(crosses, (target - ue) / xp.where(den == 0.0, 1.0, den), 1.0)
    ok = crosses & (ratio > 0.0) & (ratio <= 1.0)
    t = -xp.log(xp.where(ok, ratio, 1.0)) / P.lam
    return xp.where(ok, t, xp.inf)


def _advance_with_events(
    P: _Sub, psi: ArrayLike, w: ArrayLike, v: ArrayLike, ue: ArrayLike, xp: Backend
) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """Advance plants across one period, segment by segment, event by event.

    Each pass (:func:`_event_pass`) moves every remaining plant to its next event
    (stop, breakaway) or to the end of the period; plants that reach the end are done
    (:meth:`~halfquad_gym.backend.Arrays.solve`).
    """
    t_rem = P.dt + 0.0 * psi
    forced = 0.0 * psi  # direction imposed by a breakaway at the segment start
    failure = (
        f"more than {MAX_SEGMENTS} friction events in one period of {P.dt} s; check the friction and lag parameters"
    )
    return xp.solve(_event_pass, P, (ue,), (psi, w, v, t_rem, forced), MAX_SEGMENTS, failure)


def _event_pass(P: _Sub, args: tuple, state: tuple, xp: Backend) -> tuple[tuple, ArrayLike, tuple]:
    """One segment of :func:`_advance_with_events`: every row to its next event or to the period's end."""
    (ue,) = args
    psi, w, v, t_rem, forced = state
    drive = P.b * v
    breaks = xp.where(xp.abs(drive) > P.fs, xp.sign(drive), 0.0)
    s = xp.where(w == 0.0, xp.where(forced != 0.0, forced, breaks), xp.sign(w))
    stuck = s == 0.0
    # each row needs only one of the two event searches
    t_ev = xp.on_rows(stuck, _breakaway_time, P, (v, ue), xp.inf)
    t_ev = xp.on_rows(xp.not_(stuck), _stop_time, P, (s, w, v, ue, t_rem), t_ev)
    hit = t_ev <= t_rem
    seg = xp.minimum(t_ev, t_rem)
    p1, w1, v1 = _propagate(P, psi, w, v, ue, P.fc * s, seg, xp)
    psi = xp.where(stuck, psi, p1)
    w = xp.where(stuck | hit, 0.0, w1)
    v = v1
    forced = xp.where(hit & stuck, xp.sign(P.b * ue), 0.0)
    t_rem = xp.where(hit, t_rem - seg, 0.0)
    return (psi, w, v, t_rem, forced), xp.not_(t_rem > 0.0), (psi, w, v)
