"""The lab's identification experiments (guide, section 2.2): the fits of their recordings.

The programs are in :mod:`~halfquad_gym.excitation`, beside their sizing; the recorder,
on the simulator and on a device, in :mod:`~halfquad_gym.recording`; the recordings
and what they show (their checks, the rest bias, an encoder velocity's window) in
:mod:`~halfquad_gym.traces`.

Every experiment runs on the simulator or on recorded data.  Recorded data is a CSV
file with a header row and the columns

| column | unit | meaning |
|---|---|---|
| t | s | sample time, strictly increasing |
| voltage | V | voltage applied to both rotors |
| yaw | rad | encoder yaw angle |
| gyro | rad/s | gyro yaw rate (optional; else from yaw) |
| reference | rad | setpoint (optional; ``halfquad run`` writes it) |

Experiments
-----------
* ``free-decay``: a voltage pulse, then coasting.  ``tau`` and ``Dy = Jy / tau`` twice: by the guide's
  37 % method, and by a least-squares fit of ``w(t) = (w0 + c) e^{-t/tau} - c`` whose
  offset ``c`` also absorbs Coulomb friction (``Fc = Jy c / tau``).
* ``step``: a 20 V step, plus 12 V and 6 V steps that separate the thrust gain from Coulomb
  friction and from the thrust roll-off; the first 1.5 s of each step give the rotor's
  thrust lag (:func:`lag_step_response`).  ``Kyp`` twice: by the guide's formula
  ``Kyp = -(Jy dw/dt + Dy dw) / (2 V)`` at the end of a 4 s window of the 20 V step,
  and by least squares over the whole responses (the small-signal gain, with the
  roll-off voltage and the Coulomb friction fitted beside it).
* ``friction``: a staircase of small voltage steps in both directions.  Static friction from the
  breakaway voltage, Coulomb friction from the steady rates above it.

:func:`fit_all` runs the chain (free-decay, then step with its ``Dy``, then friction with
both), :func:`fitted_plant` turns its estimates into an :class:`AeroParams`, and
:func:`bootstrap` gives every identified field a confidence interval by measuring the
identified plant again in simulation (``halfquad identify --bootstrap``; the intervals
go into the profile file, which then randomises training within them).

The calibration of the ``lab`` profile against the guide's hardware run (Fig. 3.6)
needs the PD baseline, so it lives above this package, in :mod:`agents.commands.calibrate`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .deprecation import renamed
from .params import MIN_LAG, AeroParams
from .traces import (
    EXPERIMENTS,
    MAX_PLAUSIBLE_RATE,
    MIN_MOTION_RATE,
    Trace,
    check_trace,
    first_on,
    load_csv,
    rest_bias,
    save_csv,
    velocity_window,
)

__all__ = [
    "Trace",
    "load_csv",
    "save_csv",
    "identify_free_decay",
    "identify_step",
    "identify_friction",
    "lag_step_response",
    "check_trace",
    "first_on",
    "rest_bias",
    "MAX_PLAUSIBLE_RATE",
    "MIN_MOTION_RATE",
    "fit",
    "fit_all",
    "fitted_plant",
    "PROFILE_ESTIMATES",
    "FALLBACK_ESTIMATES",
    "estimated_fields",
    "velocity_window",
    "GUIDE_FREE_DECAY_TAU",
    "EXPERIMENTS",
]

#: the guide's free-decay result (section 2.2.1): tau = 1.00 s from w0 = 0.56 rad/s, and its band
GUIDE_FREE_DECAY_TAU = (1.00, 0.1)


def identify_free_decay(trace: Trace, Jy: float) -> dict[str, Any]:
    """``tau`` and ``Dy`` from a free-decay test, by the guide's 37 % method and by least squares.

    Parameters
    ----------
    trace : Trace
        Pulse, then coasting at 0 V.
    Jy : float
        Known inertia, kg m^2 (from geometry).

    Returns
    -------
    dict
        ``Dy`` (least squares) with its residual, ``Dy_guide``, ``tau``, ``tau_guide``, and the
        Coulomb friction ``coulomb_friction`` seen by the fit.
    """
    check_trace(trace, "free-decay")
    t_on = first_on(trace)
    w = trace.rate() - rest_bias(trace, t_on)
    on = np.abs(trace.voltage) > 1e-9
    last_on = int(np.flatnonzero(on)[-1])
    coast = np.arange(last_on + 1, trace.t.size)
    if coast.size < 10:
        raise ValueError("free-decay trace has fewer than 10 samples after the pulse")
    sgn = math.copysign(1.0, w[coast[0]] if w[coast[0]] != 0 else trace.voltage[last_on])
    ws = sgn * w
    # the guide's method: from the peak rate w0 after the pulse to 37 % of it
    i0 = coast[int(np.argmax(ws[coast[: max(10, coast.size // 4)]]))]
    w0 = ws[i0]
    below = np.flatnonzero(ws[i0:] <= 0.37 * w0)
    if below.size == 0:
        raise ValueError("the rate never decays to 37 % of its peak: record a longer coast")
    i1 = i0 + int(below[0])
    tau_guide = float(trace.t[i1] - trace.t[i0])
    # least squares: w = A e^{-(t - t0)/tau} - c over the coast while it still moves
    t_lag = trace.t[last_on] + 0.6  # let the thrust lag die out
    moving = np.flatnonzero((trace.t > t_lag) & (ws > 0.08 * w0))
    idx = moving[moving >= i0]
    if idx.size < 10:
        raise ValueError("too few moving samples in the coast for the fit")
    tt, yy = trace.t[idx] - trace.t[idx[0]], ws[idx]
    from scipy.optimize import minimize_scalar

    def sse(tau: float) -> tuple[float, np.ndarray]:
        X = np.column_stack([np.exp(-tt / tau), -np.ones_like(tt)])
        coef, *_ = np.linalg.lstsq(X, yy, rcond=None)
        r = yy - X @ coef
        return float(r @ r), coef

    taus = np.geomspace(0.05, 20.0, 400)
    k = int(np.argmin([sse(x)[0] for x in taus]))
    res = minimize_scalar(lambda x: sse(x)[0], bounds=(taus[max(k - 1, 0)], taus[min(k + 1, 399)]), method="bounded")
    tau = float(res.x)
    err, (_, c) = sse(tau)
    rms = math.sqrt(err / tt.size)
    return {
        "tau": tau,
        "Dy": Jy / tau,
        "Dy_residual": rms,
        "tau_guide": tau_guide,
        "Dy_guide": Jy / tau_guide,
        "coulomb_friction": max(0.0, float(c) * Jy / tau),
        "w0": float(w0),
    }


def identify_step(traces: list[Trace], Jy: float, Dy: float, window: float = 4.0) -> dict[str, Any]:
    """``Kyp`` from step tests, by the guide's formula and by least squares.

    Parameters
    ----------
    traces : list of Trace
        One or more voltage steps from rest; the first is the guide's (20 V).  With two
        or more different voltages the fit separates thrust from Coulomb friction.
    Jy, Dy : float
        Known inertia (kg m^2) and damping (N m s/rad, from the free-decay test).
    window : float
        The guide's window after the step, s (4 s).

    Returns
    -------
    dict
        ``Kyp`` (least squares) with ``Kyp_residual``, ``Kyp_guide``, and
        ``coulomb_friction`` where it can be separated.
    """
    a = Dy / Jy
    rows, rhs, per = [], [], []
    starts: list[tuple[np.ndarray, np.ndarray, float, float]] = []
    guide = None
    for tr in traces:
        check_trace(tr, "step")
        t_on = first_on(tr)
        V = float(np.median(tr.voltage[tr.t >= t_on]))
        w = tr.rate() - rest_bias(tr, t_on)
        if guide is None:
            # the guide's formula, Jy dw/dt + Dy dw = -2 Kyp V, read at the end of the window
            t1 = t_on + min(window, float(tr.t[-1]) - t_on)  # a step sized shorter for a fast Aero: its end
            if t1 - t_on < 0.75:
                raise ValueError(f"the step trace must last at least 0.75 s after the step (the guide: {window} s)")
            near = (tr.t >= t1 - 0.25) & (tr.t <= t1)
            slope = np.polyfit(tr.t[near], w[near], 1)[0]
            dw = float(np.mean(w[near]))
            guide = -(Jy * slope + Dy * dw) / (2.0 * V)
        # least squares: after the thrust lag, w = w_ss + A e^{-a (t - t_on)}
        sel = tr.t >= t_on + 0.5
        tt = tr.t[sel] - t_on
        X = np.column_stack([np.ones_like(tt), np.exp(-a * tt)])
        coef, *_ = np.linalg.lstsq(X, w[sel], rcond=None)
        per.append(float(np.sqrt(np.mean((w[sel] - X @ coef) ** 2))))
        # a w_ss = b V - fc sign(V), with b = -2 Kyp / Jy
        rows.append([V, -math.copysign(1.0, V)])
        rhs.append(a * coef[0])
        starts.append((tr.t - t_on, w, float(coef[0]), V))
    A = np.array(rows)
    volts, y = A[:, 0], np.array(rhs)
    if guide is None:
        raise ValueError("identify_step needs at least one step trace")
    if len(traces) >= 3:  # thrust b V0 tanh(V / V0) and Coulomb friction, by least squares
        from scipy.optimize import least_squares

        def resid(x: np.ndarray) -> np.ndarray:
            b, inv_v0, fc = x
            thrust = volts if inv_v0 <= 1e-9 else np.tanh(volts * inv_v0) / inv_v0
            return b * thrust - fc * np.sign(volts) - y

        sol = least_squares(resid, x0=[y[0] / volts[0], 0.01, 0.0], bounds=([-np.inf, 0.0, 0.0], [np.inf, 1.0, np.inf]))
        b, inv_v0, fc = sol.x
        v0 = 1.0 / inv_v0 if inv_v0 > 1e-9 else math.inf
        # a roll-off ten times beyond the largest step is indistinguishable from linear: report 0
        linear = v0 >= 10 * np.abs(volts).max()
        extra = {"coulomb_friction_step": float(fc * Jy), "thrust_rolloff": 0.0 if linear else v0}
    elif len(traces) == 2 and np.linalg.matrix_rank(A) == 2:
        (b, fc), *_ = np.linalg.lstsq(A, y, rcond=None)
        extra = {"coulomb_friction_step": float(fc * Jy)}
    else:
        b, extra = float(np.mean(y / volts)), {}
    fc_rate = extra["coulomb_friction_step"] / Jy if "coulomb_friction_step" in extra else 0.0
    out = {"Kyp": float(-b * Jy / 2.0), "Kyp_residual": float(np.mean(per)), "Kyp_guide": float(guide)}
    out.update(extra)
    out["thrust_lag"] = _fit_lag(starts, a, fc_rate)
    return out


def lag_step_response(s: np.ndarray, lag: float, tau: float) -> np.ndarray:
    """Unit-gain rate response to a voltage step through a first-order thrust lag.

    ``w(s) / w_ss = 1 - (tau e^{-s/tau} - lag e^{-s/lag}) / (tau - lag)`` for ``s >= 0``
    (``1 - e^{-s/tau}`` without lag): the mechanical time constant ``tau = Jy/Dy`` and
    the lag in series, starting with zero acceleration.
    """
    s = np.maximum(s, 0.0)
    if lag <= 0.0:
        return -np.expm1(-s / tau)
    return 1.0 - (tau * np.exp(-s / tau) - lag * np.exp(-s / lag)) / (tau - lag)


def _fit_lag(starts: list[tuple[np.ndarray, np.ndarray, float, float]], a: float, fc_rate: float) -> float:
    """The thrust lag, s, from the first 1.5 s of each step: the median of per-step fits.

    With the steady rate and the Coulomb friction known from the fits above, each step's
    start ``w = (w_ss + c) g(s; lag) - c (1 - e^{-a s})`` (``c = fc / a``, the friction
    acting from the start of motion) has the lag as its only unknown.
    """
    from scipy.optimize import minimize_scalar

    tau, c = 1.0 / a, fc_rate / a
    lags = []
    for s, w, w_ss, V in starts:
        sel = (s >= 0.0) & (s <= 1.5)
        ss, ws = s[sel], math.copysign(1.0, V) * w[sel]
        amp = abs(w_ss) + c
        h = -np.expm1(-ss / tau)

        def sse(lag: float, ss: np.ndarray = ss, ws: np.ndarray = ws, amp: float = amp, h: np.ndarray = h) -> float:
            r = ws - (amp * lag_step_response(ss, lag, tau) - c * h)
            return float(r @ r)

        res = minimize_scalar(sse, bounds=(0.0, 0.5 * tau), method="bounded", options={"xatol": 1e-5})
        lag = float(res.x)
        lags.append(lag if sse(lag) < sse(0.0) else 0.0)
    lag = float(np.median(lags))
    return lag if lag >= MIN_LAG else 0.0


def identify_friction(traces: list[Trace], Jy: float, Dy: float, Kyp: float) -> dict[str, Any]:
    """Static (breakaway) and Coulomb friction from staircase tests, one per direction.

    The breakaway voltage is midway between the last level at which the yaw stays put and
    the first at which it moves (more than 3 encoder counts); ``Fs = 2 |Kyp| V_b``, known
    to ``static_friction_resolution`` (half a staircase step).  Above it, the steady rate
    at each held level obeys ``Dy w = -2 Kyp V - Fc sign(V)``.
    """
    fs, fcs, res, half_steps = [], [], [], []
    for tr in traces:
        check_trace(tr, "friction")
        sign = math.copysign(1.0, float(np.sum(tr.voltage)))
        w = tr.rate() - rest_bias(tr, first_on(tr))
        levels, starts = np.unique(np.round(tr.voltage, 9), return_index=True)
        order = np.argsort(starts)
        levels, starts = levels[order], starts[order]
        ends = np.append(starts[1:], tr.t.size)
        yaw0 = tr.yaw[0]
        vb = None
        steady_v, steady_w = [], []
        for lv, i0, i1 in zip(levels, starts, ends, strict=True):
            moved = np.abs(tr.yaw[i1 - 1] - yaw0) > 3 * (2 * math.pi / 4096)
            if vb is None and moved and abs(lv) > 0:
                prev = levels[max(0, list(levels).index(lv) - 1)]
                vb = 0.5 * (abs(lv) + abs(prev))
                half_steps.append(0.5 * abs(abs(lv) - abs(prev)))
            span = tr.t[i1 - 1] - tr.t[i0]
            if vb is not None and span >= 3.0:
                tail = slice(i1 - max(5, (i1 - i0) // 3), i1)
                steady_v.append(abs(lv))
                steady_w.append(sign * float(np.mean(w[tail])))
        if vb is None:
            raise ValueError("the yaw never broke away: raise the staircase's top voltage")
        fs.append(2 * abs(Kyp) * vb)
        if len(steady_v) >= 2:
            V = np.array(steady_v)
            fc = 2 * abs(Kyp) * V - Dy * np.array(steady_w)
            fcs.append(float(np.mean(fc)))
            res.append(float(np.std(fc)))
    out = {
        "static_friction": float(np.mean(fs)),
        "static_friction_residual": float(np.std(fs)),
        # the breakaway lies somewhere between two levels: +/- half a step, whatever the noise
        "static_friction_resolution": 2 * abs(Kyp) * max(half_steps),
    }
    if fcs:
        out["coulomb_friction"] = float(np.mean(fcs))
        out["coulomb_friction_residual"] = float(np.mean(res))
    return out


# ---------------------------------------------------------------------------
# The chain of experiments, and its uncertainty
# ---------------------------------------------------------------------------

#: which estimate sets which :class:`AeroParams` field of an identified plant: field -> (experiment, key), the
#: first of :data:`FALLBACK_ESTIMATES` where this one was not made
PROFILE_ESTIMATES: dict[str, tuple[str, str]] = {
    "Dy": ("free-decay", "Dy"),
    "Kyp": ("step", "Kyp"),
    "thrust_rolloff": ("step", "thrust_rolloff"),
    "thrust_lag": ("step", "thrust_lag"),
    "coulomb_friction": ("friction", "coulomb_friction"),
    "static_friction": ("friction", "static_friction"),
}
#: where a field comes from when its experiment ran without its estimate: on an Aero 2 the staircase has no steady
#: levels (its damping never brings the yaw to a steady rate within a hold), so the Coulomb friction comes
#: from the step tests, or else from the free decay's coast
FALLBACK_ESTIMATES: dict[str, tuple[tuple[str, str], ...]] = {
    "coulomb_friction": (("step", "coulomb_friction_step"), ("free-decay", "coulomb_friction")),
}


def estimated_fields(results: Mapping[str, Mapping[str, Any]]) -> dict[str, tuple[str, str]]:
    """Each field ``results`` estimated, and the (experiment, key) it comes from (:data:`PROFILE_ESTIMATES`)."""
    out = {}
    for fld, first in PROFILE_ESTIMATES.items():
        # the fallbacks stand in for an experiment that ran without this estimate, not for one never run
        alternatives = FALLBACK_ESTIMATES.get(fld, ()) if first[0] in results else ()
        for kind, key in (first, *alternatives):
            if kind in results and key in results[kind]:
                out[fld] = (kind, key)
                break
    return out


def fit(kind: str, traces: Sequence[Trace], Jy: float, Dy: float, Kyp: float) -> dict[str, Any]:
    """Fit one experiment: ``free-decay`` (one trace), ``step`` or ``friction`` (one or more).

    ``Dy`` and ``Kyp`` are what the experiment needs from the earlier ones (see :func:`fit_all`).
    """
    if kind == "free-decay":
        if len(traces) != 1:
            raise ValueError(f"the free-decay test fits one trace, got {len(traces)}")
        return identify_free_decay(traces[0], Jy)
    if kind == "step":
        return identify_step(list(traces), Jy, Dy)
    if kind == "friction":
        return identify_friction(list(traces), Jy, Dy, Kyp)
    raise ValueError(f"unknown experiment {kind!r}; allowed: {list(EXPERIMENTS)}")


def fit_all(traces: Mapping[str, Sequence[Trace]], base: AeroParams) -> dict[str, dict[str, Any]]:
    """Fit every experiment in ``traces`` in the lab's order: free-decay, step, friction.

    The step test uses the free-decay test's ``Dy``, the friction test that and the
    step test's ``Kyp``; an experiment that was not run leaves ``base``'s value (``Jy``
    always comes from ``base``: the geometry).
    """
    unknown = sorted(set(traces) - set(EXPERIMENTS))
    if unknown:
        raise ValueError(f"unknown experiment(s) {unknown}; allowed: {list(EXPERIMENTS)}")
    Dy, Kyp = base.Dy, base.Kyp
    out: dict[str, dict[str, Any]] = {}
    for kind in EXPERIMENTS:
        if kind in traces:
            out[kind] = r = fit(kind, traces[kind], base.Jy, Dy, Kyp)
            Dy = r["Dy"] if kind == "free-decay" else Dy
            Kyp = r["Kyp"] if kind == "step" else Kyp
    return out


def fitted_plant(base: AeroParams, results: Mapping[str, Mapping[str, Any]]) -> AeroParams:
    """``base`` with every field that ``results`` (of :func:`fit_all`) estimated (:data:`PROFILE_ESTIMATES`).

    Static friction is kept at least the Coulomb friction, as the plant requires.
    """
    values: dict[str, Any] = {fld: float(results[kind][key]) for fld, (kind, key) in estimated_fields(results).items()}
    if "static_friction" in values or "coulomb_friction" in values:
        fc = values.get("coulomb_friction", base.coulomb_friction)
        values["static_friction"] = max(values.get("static_friction", base.static_friction), fc)
    return replace(base, **values)


#: the names of 0.4 that moved: the input programs beside their sizing, the recorder beside the traces
MOVED = {
    "free_decay_input": "excitation",
    "step_input": "excitation",
    "friction_input": "excitation",
    "GUIDE_PULSE": "excitation",
    "simulate": "recording",
    "simulate_batch": "recording",
    "record": "recording",
    "voltage_in_effect": "recording",
    "guide_free_decay": "excitation",
}


def __getattr__(name: str) -> Any:
    """The moved names (:data:`MOVED`), for one release, with a ``DeprecationWarning``."""
    if name not in MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    module = f"halfquad_gym.{MOVED[name]}"
    return renamed(f"halfquad_gym.identify.{name}", f"{module}.{name}", getattr(importlib.import_module(module), name))
