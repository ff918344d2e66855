"""Scores of one step response against the lab's specifications.

Definitions follow the lab guide and ``control.step_info``:

* the final value ``y_f`` is the mean of the response over its last second;
* overshoot is measured against the response's own final value,
  ``PO = 100 (peak - y_f) / |y_f - r0|`` with the peak taken in the step's
  direction, and 0 if the response never exceeds ``y_f``;
* peak time is the time of that peak, from the step;
* rise time is 10 % to 90 % of ``y_f - r0``; settling time the last time the
  response is outside 2 % of ``|y_f - r0|`` around ``y_f``;
* steady-state error is ``|r1 - y_f|``;
* saturated time is the time spent at 99 % of the voltage limit or beyond.

So a response that stops beyond the setpoint without ever exceeding its own final
value, like the guide's hardware run (48.3 deg for 45 deg), shows PO = 0 % and
e_ss = 3.3 deg.  Angles go in as radians; results carry their units in their names.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .specs import LAB_SPECS, SATURATION_FRACTION, Specs

__all__ = [
    "Specs",
    "LAB_SPECS",
    "StepMetrics",
    "step_metrics",
    "TrackingMetrics",
    "tracking_metrics",
    "RejectionMetrics",
    "rejection_metrics",
    "SATURATION_FRACTION",
    "spec_text",
]


@dataclass(frozen=True, kw_only=True)
class _Scored:
    """What every record holds besides its own metrics (the IAE and the voltage spec's two figures),
    its verdicts (``passed`` when every check of ``checks`` holds) and a flat ``as_dict``."""

    iae: float
    saturated_time_s: float
    max_abs_voltage: float
    specs: Specs = LAB_SPECS

    def _own_checks(self, s: Specs) -> dict[str, bool]:  # pragma: no cover - each record defines its own
        raise NotImplementedError

    @property
    def checks(self) -> dict[str, bool]:
        """Pass/fail of each spec by name: the record's own, then the voltage spec."""
        voltage = _voltage_ok(self.saturated_time_s, self.max_abs_voltage, self.specs)
        return {**self._own_checks(self.specs), "voltage": voltage}

    @property
    def passed(self) -> bool:
        """True when every spec is met."""
        return all(self.checks.values())

    def as_dict(self) -> dict[str, float | bool]:
        """Flat record with the checks and ``passed`` (no ``specs``)."""
        d = asdict(self)
        d.pop("specs")
        d.update({f"pass_{k}": v for k, v in self.checks.items()})
        d["passed"] = self.passed
        return d


@dataclass(frozen=True)
class StepMetrics(_Scored):
    """Metrics of one step response, and their check against :class:`Specs`."""

    peak_time_s: float
    overshoot_pct: float
    steady_state_error_deg: float
    rise_time_s: float
    settling_time_s: float
    final_value_deg: float
    peak_value_deg: float

    def _own_checks(self, s: Specs) -> dict[str, bool]:
        eps = 1e-9  # times are sums of sample periods: allow for their rounding
        return {
            "e_ss": self.steady_state_error_deg <= s.steady_state_error_deg,
            "t_p": self.peak_time_s <= s.peak_time_s + eps,
            "PO": self.overshoot_pct <= s.overshoot_pct,
        }


def _voltage_ok(saturated_time_s: float, max_abs_voltage: float, s: Specs) -> bool:
    """The voltage spec: at most ``s.saturated_time_s`` at the limit, never beyond it."""
    eps = 1e-9  # times are sums of sample periods: allow for their rounding
    return saturated_time_s <= s.saturated_time_s + eps and max_abs_voltage <= s.voltage_limit * (1 + eps)


def _saturation(t: np.ndarray, u: ArrayLike | None, voltage_limit: float) -> tuple[np.ndarray, float, float]:
    """Each sample's period (the last repeats), the time at the limit and the largest |u| (0 without ``u``)."""
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    if u is None:
        return dt, 0.0, 0.0
    ua = np.abs(_as_1d("u", u, t.size))
    return dt, float(np.sum(dt[ua >= SATURATION_FRACTION * voltage_limit])), float(ua.max())


def _as_1d(name: str, x: Any, n: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if n is not None and a.size != n:
        raise ValueError(f"{name} must have the same length as t ({n}), got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _record(
    t: ArrayLike, y: ArrayLike, u: ArrayLike | None, voltage_limit: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """A record checked as every metric needs it: ``t``, ``y``, each sample's period, the time at the
    voltage limit and the largest ``|u|`` (:func:`_saturation`)."""
    t = _as_1d("t", t)
    y = _as_1d("y", y, t.size)
    if t.size < 3 or np.any(np.diff(t) <= 0):
        raise ValueError("t must hold at least 3 strictly increasing times")
    return (t, y, *_saturation(t, u, voltage_limit))


def _effort(error: np.ndarray, dt: np.ndarray, sat: float, umax: float, specs: Specs) -> dict[str, Any]:
    """The fields every score shares (:class:`_Scored`): the IAE of ``|error|`` and the voltage's."""
    return {"iae": float(np.sum(error * dt)), "saturated_time_s": sat, "max_abs_voltage": umax, "specs": specs}


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    r0: float,
    r1: float,
    u: ArrayLike | None = None,
    *,
    final_window: float = 1.0,
    voltage_limit: float = LAB_SPECS.voltage_limit,
    specs: Specs = LAB_SPECS,
) -> StepMetrics:
    """Score one recorded step response.

    Every scorer takes the record first, positionally, as ``(t, y, setpoint, u)``, and its
    options by keyword.

    Parameters
    ----------
    t : array_like
        Sample times, s, increasing; ``t[0]`` is the instant of the step.
    y : array_like
        Yaw at those times, rad.
    r0, r1 : float
        Setpoint before and after the step, rad.  ``r1 != r0``.
    u : array_like, optional
        Applied voltage, V, held from each sample to the next.
    final_window : float
        Length of the tail, s, averaged for the final value.
    voltage_limit : float
        The plant's saturation level, V, for ``saturated_time_s``; the spec's 24 V by default.
    specs : Specs
        Bounds to check against; the lab's by default.

    Examples
    --------
    A yaw that jumps to the setpoint and overshoots it by 10 % for the first second:

    >>> import numpy as np
    >>> t = np.arange(0.0, 10.0, 0.02)
    >>> y = np.where(t < 1.0, 1.1, 1.0)
    >>> m = step_metrics(t, y, 0.0, 1.0)
    >>> round(m.overshoot_pct, 6), m.steady_state_error_deg, m.checks["PO"]
    (10.0, 0.0, False)

    Returns
    -------
    StepMetrics
    """
    t, y, dt, sat, umax = _record(t, y, u, voltage_limit)
    if not (math.isfinite(r0) and math.isfinite(r1)) or r0 == r1:
        raise ValueError(f"r0 and r1 must be finite and differ, got r0={r0!r}, r1={r1!r}")
    if not 0 < final_window < t[-1] - t[0]:
        raise ValueError(f"final_window={final_window!r} s must be positive and shorter than the record")
    direction = 1.0 if r1 > r0 else -1.0
    tt = t - t[0]
    tail = tt >= tt[-1] - final_window
    yf = float(np.mean(y[tail]))
    amp = yf - r0  # the response's own step
    z = direction * (y - yf)  # > 0 beyond the final value
    ipk = int(np.argmax(direction * y))
    peak = float(y[ipk])
    peak_time = float(tt[ipk])
    if abs(amp) > 0.0 and direction * amp > 0.0:
        overshoot = max(0.0, float(z[ipk]) / abs(amp) * 100.0)
        frac = (y - r0) / amp
        above10 = np.flatnonzero(frac >= 0.1)
        above90 = np.flatnonzero(frac >= 0.9)
        rise = float(tt[above90[0]] - tt[above10[0]]) if above90.size and above10.size else math.inf
        outside = np.flatnonzero(np.abs(y - yf) > 0.02 * abs(amp))
        settling = 0.0 if outside.size == 0 else float(tt[min(outside[-1] + 1, tt.size - 1)])
    else:  # the response went the wrong way or not at all: PO, rise and settling are undefined
        overshoot, rise, settling = math.nan, math.nan, math.nan  # (as control.step_info leaves them)
    return StepMetrics(
        peak_time_s=peak_time,
        overshoot_pct=overshoot,
        steady_state_error_deg=math.degrees(abs(r1 - yf)),
        rise_time_s=rise,
        settling_time_s=settling,
        final_value_deg=math.degrees(yf),
        peak_value_deg=math.degrees(peak),
        **_effort(np.abs(r1 - y), dt, sat, umax, specs),
    )


@dataclass(frozen=True)
class TrackingMetrics(_Scored):
    """Scores of a moving setpoint (e.g. a sine): how closely the yaw follows it.

    The lab has no tracking spec; its steady-state bound serves as one: the rms error
    must stay within ``steady_state_error_deg``, with the voltage spec as for steps.
    """

    rms_error_deg: float
    max_error_deg: float
    #: the time shift of the reference that best matches the yaw, s (positive: the yaw lags)
    lag_s: float

    def _own_checks(self, s: Specs) -> dict[str, bool]:
        return {"tracking": self.rms_error_deg <= s.steady_state_error_deg}


def tracking_metrics(
    t: ArrayLike,
    y: ArrayLike,
    r: ArrayLike,
    u: ArrayLike | None = None,
    *,
    voltage_limit: float = LAB_SPECS.voltage_limit,
    specs: Specs = LAB_SPECS,
) -> TrackingMetrics:
    """Score one recorded response to a moving setpoint ``r`` (rad, one per sample of ``t``).

    ``lag_s`` is the shift ``tau`` in ``[-0.25, 2]`` s that minimises the rms of
    ``y(t) - r(t - tau)`` (``r`` interpolated linearly) over the samples from 1 s on, on a
    grid of a tenth of the sample period: a ramp's lag is its steady error over its rate,
    a sine's its phase lag over its angular frequency.  ``u``, ``voltage_limit`` and
    ``specs`` are :func:`step_metrics`'.
    """
    t, y, dt, sat, umax = _record(t, y, u, voltage_limit)
    r = _as_1d("r", r, t.size)
    e = np.abs(r - y)
    return TrackingMetrics(
        rms_error_deg=math.degrees(math.sqrt(float(np.sum(e**2 * dt)) / float(np.sum(dt)))),
        max_error_deg=math.degrees(float(e.max())),
        lag_s=_lag(t, y, r),
        **_effort(e, dt, sat, umax, specs),
    )


LAG_RANGE_S = (-0.25, 2.0)


def _lag(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> float:
    """The reference shift that best matches ``y`` (see :func:`tracking_metrics`); NaN on too short a record."""
    lo, hi = LAG_RANGE_S
    keep = t >= t[0] + 1.0
    if keep.sum() < 3:
        return math.nan
    step = float(np.median(np.diff(t))) / 10.0
    taus = np.arange(lo, hi + step / 2, step)
    shifted = np.interp(t[keep][None, :] - taus[:, None], t, r)  # r(t - tau), held at its ends
    cost = np.mean((y[keep][None, :] - shifted) ** 2, axis=1)
    return float(taus[int(np.argmin(cost))])


@dataclass(frozen=True)
class RejectionMetrics(_Scored):
    """Scores of holding a setpoint through a disturbance.

    The yaw must come back within the lab's steady-state band (``steady_state_error_deg``,
    2 deg) within its peak-time spec (2 s) of ``recover_from`` (the disturbance's onset, or
    its end for one that lasts a while) and stay there, never leave the setpoint by more
    than ``deviation_bound_deg``, and keep the voltage spec.
    """

    max_deviation_deg: float
    #: from ``recover_from`` until the yaw is back within the band for good, s (inf: never)
    recovery_time_s: float
    deviation_bound_deg: float

    def _own_checks(self, s: Specs) -> dict[str, bool]:
        return {
            "deviation": self.max_deviation_deg <= self.deviation_bound_deg,
            "recovery": self.recovery_time_s <= s.peak_time_s + 1e-9,
        }


def rejection_metrics(
    t: ArrayLike,
    y: ArrayLike,
    r: float,
    u: ArrayLike | None = None,
    *,
    recover_from: float,
    deviation_bound_deg: float,
    voltage_limit: float = LAB_SPECS.voltage_limit,
    specs: Specs = LAB_SPECS,
) -> RejectionMetrics:
    """Score one record of holding the setpoint ``r`` (rad) from the disturbance's onset (``t[0]``) on.

    Parameters
    ----------
    t, y : array_like
        Times (s) from the onset, and the yaw (rad).
    r : float
        The setpoint held, rad.
    u : array_like, optional
        Applied voltage, V, as for :func:`step_metrics`.
    recover_from : float
        Time (s, on the scale of ``t``) from which the recovery is timed.
    deviation_bound_deg : float
        The largest deviation allowed, deg.
    voltage_limit, specs
        As for :func:`step_metrics`.
    """
    t, y, dt, sat, umax = _record(t, y, u, voltage_limit)
    e = np.abs(y - r)
    out = np.flatnonzero((e > math.radians(specs.steady_state_error_deg)) & (t >= recover_from - 1e-9))
    if out.size == 0:
        recovery = 0.0
    elif out[-1] == t.size - 1:
        recovery = math.inf  # outside the band at the end of the record
    else:
        recovery = max(float(t[out[-1] + 1]) - recover_from, 0.0)
    return RejectionMetrics(
        max_deviation_deg=math.degrees(float(e.max())),
        recovery_time_s=recovery,
        deviation_bound_deg=float(deviation_bound_deg),
        **_effort(e, dt, sat, umax, specs),
    )


def spec_text(key: str, value: float, specs: Specs = LAB_SPECS) -> str:
    """A metric as reports print it: overshoot with one decimal, or two within 10 % of its bound
    (so 7.46 % does not read as the limit itself); times and angles with two."""
    if not math.isfinite(value):  # undefined (a response that never moved): "-"
        return "-" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if key == "overshoot_pct":
        near = abs(value - specs.overshoot_pct) <= 0.1 * specs.overshoot_pct
        return f"{value:.2f}" if near else f"{value:.1f}"
    return f"{value:.2f}"
