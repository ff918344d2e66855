"""The time-optimal limit: how fast any controller could move the yaw, under the voltage limit.

For a step of ``D`` rad from rest, the shortest time to arrive at rest at the setpoint
with ``|u| <= V`` is that of bang-bang control with one switch (Pontryagin's principle
for this second-order plant with real poles): full voltage towards the setpoint until
the switch, full voltage against it until the yaw stops there.  With damping ``a =
Dy / Jy``, the thrust's acceleration ``B = |2 Kyp| u_e / Jy`` at the limit (``u_e`` after
the dead zone and roll-off) and the Coulomb friction's ``f = Fc / Jy``, the rate obeys
``w' = -a w + (B - f)`` while accelerating and ``w' = -a w - (B + f)`` while braking, so
both phases are closed form:

    w1 = (B - f) E(t1),  x1 = (B - f) F(t1),   E(t) = (1 - e^{-a t}) / a,  F(t) = (t - E(t)) / a
    t2 = log(1 + a w1 / (B + f)) / a,         x2 = w1 E(t2) - (B + f) F(t2)

and the switch time ``t1`` solves ``x1 + x2 = D`` (``scipy.optimize.brentq``; the
distance grows with ``t1``).  The limit is ``t1 + t2``.  It ignores the sampling (a
controller at 50 Hz can only switch on its grid, so it is slower still) and holds for
any controller, since every response peaking at the setpoint has stopped there.

* A plant with thrust lag gets the limit of the same plant without it, a lower bound:
  the lagged thrust voltage never leaves ``[-V, V]`` either, so every trajectory of the
  lagged plant is one of the plant without lag.
* The lab's 0.5 s saturation budget (time at 99 % of the limit or beyond, as
  :mod:`~halfquad_gym.metrics` counts it) binds only above 99 %: bang-bang control at
  just under 99 % of the limit never counts as saturated.  So the budgeted limit lies
  between ``time_optimal(V)`` and ``time_optimal(0.99 V)``, within 1 % of each other
  (:func:`budget_limits`).
"""

from __future__ import annotations

import math

from . import dynamics
from .params import AeroParams
from .specs import SATURATION_FRACTION

__all__ = ["time_optimal", "budget_limits", "switch_time"]


def _E(a: float, t: float) -> float:
    return t if a == 0.0 else -math.expm1(-a * t) / a


def _F(a: float, t: float) -> float:
    return t * t / 2.0 if a == 0.0 else (t - _E(a, t)) / a


def _phases(params: AeroParams, voltage: float | None) -> tuple[float, float, float]:
    """``(a, B - f, B + f)``, or ``B - f <= 0`` where the thrust cannot move the yaw."""
    coef = dynamics.plant_coefficients(params, 0.02)
    v = params.voltage_limit if voltage is None else min(float(voltage), params.voltage_limit)
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"voltage must be a positive number of V, got {voltage!r}")
    accel = abs(coef.b) * abs(float(dynamics.thrust_voltage(coef, v)))
    if accel <= coef.fs:  # the motors cannot break the yaw away
        return coef.a, 0.0, accel + coef.fc
    return coef.a, accel - coef.fc, accel + coef.fc


def _brake(a: float, w1: float, c2: float) -> tuple[float, float]:
    """Time and distance to stop from rate ``w1`` at deceleration ``c2 + a w``."""
    t2 = w1 / c2 if a == 0.0 else math.log1p(a * w1 / c2) / a
    return t2, w1 * _E(a, t2) - c2 * _F(a, t2)


def switch_time(params: AeroParams, distance: float, voltage: float | None = None) -> tuple[float, float]:
    """The bang-bang switch ``t1`` and the stop ``t1 + t2`` (s) for a move of ``distance`` rad from rest.

    Parameters
    ----------
    params : AeroParams
        The plant (its thrust lag is ignored: see the module doc).
    distance : float
        Size of the step, rad (its sign does not matter: the plant is symmetric).
    voltage : float, optional
        The voltage bound, V (the plant's limit by default; never above it).

    Returns
    -------
    tuple of float
        ``(t1, t1 + t2)``; ``(inf, inf)`` where the thrust cannot overcome the static friction.
    """
    D = abs(float(distance))
    if not math.isfinite(D):
        raise ValueError(f"distance must be a finite angle in rad, got {distance!r}")
    if D == 0.0:
        return 0.0, 0.0
    a, c1, c2 = _phases(params, voltage)
    if c1 <= 0.0:
        return math.inf, math.inf

    def reach(t1: float) -> float:
        w1 = c1 * _E(a, t1)
        return c1 * _F(a, t1) + _brake(a, w1, c2)[1] - D

    import scipy.optimize  # here: the core import stays free of scipy

    hi = 0.1
    while reach(hi) < 0.0:
        hi *= 2.0
    t1 = float(scipy.optimize.brentq(reach, 0.0, hi, xtol=1e-14, rtol=1e-14))
    return t1, t1 + _brake(a, c1 * _E(a, t1), c2)[0]


def time_optimal(params: AeroParams, distance: float, voltage: float | None = None) -> float:
    """The shortest time (s) to move the yaw ``distance`` rad from rest to rest with ``|u| <= voltage``.

    See :func:`switch_time` for the arguments; ``inf`` where the thrust cannot move the yaw.
    """
    return switch_time(params, distance, voltage)[1]


def budget_limits(params: AeroParams, distance: float) -> tuple[float, float]:
    """Bounds ``(lo, hi)`` of the time-optimal move within the lab's saturation budget, s.

    ``lo`` is the limit at full voltage; ``hi`` at 99 % of it, which never counts as
    saturated (see the module doc).  The budgeted optimum lies between them.
    """
    return time_optimal(params, distance), time_optimal(params, distance, SATURATION_FRACTION * params.voltage_limit)
