"""The lab's identification experiments (guide, section 2.2) and the ``lab`` calibration.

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

import contextlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .env import HalfQuadYawEnv
from .params import MIN_LAG, MIN_VELOCITY_WINDOW, AeroParams
from .plant import SimulatedPlant
from .traces import Trace, load_csv, save_csv

__all__ = [
    "Trace",
    "load_csv",
    "save_csv",
    "simulate",
    "record",
    "voltage_in_effect",
    "free_decay_input",
    "step_input",
    "friction_input",
    "identify_free_decay",
    "identify_step",
    "identify_friction",
    "lag_step_response",
    "guide_free_decay",
    "check_trace",
    "fit",
    "fit_all",
    "fitted_plant",
    "simulate_batch",
    "PROFILE_ESTIMATES",
    "FALLBACK_ESTIMATES",
    "estimated_fields",
    "velocity_window",
    "GUIDE_FREE_DECAY_TAU",
    "EXPERIMENTS",
]

#: the guide's free-decay result (section 2.2.1): tau = 1.00 s from w0 = 0.56 rad/s, and its band
GUIDE_FREE_DECAY_TAU = (1.00, 0.1)
#: the pulse (V, s) that makes the simulated Aero coast from about the guide's 0.56 rad/s
GUIDE_PULSE = (8.0, 0.5)


def free_decay_input(
    dt: float, pulse_v: float = 24.0, t_on: float = 1.0, width: float = 3.0, T: float = 8.0
) -> np.ndarray:
    """Voltage of the free-decay test: a pulse of ``pulse_v`` V for ``width`` s, then 0."""
    t = np.arange(int(round(T / dt))) * dt
    return np.where((t >= t_on) & (t < t_on + width), pulse_v, 0.0)


def step_input(dt: float, volts: float = 20.0, t_on: float = 1.0, T: float = 5.0) -> np.ndarray:
    """Voltage of the step test: ``volts`` from ``t_on`` on (the guide: 20 V at 1 s)."""
    t = np.arange(int(round(T / dt))) * dt
    return np.where(t >= t_on, volts, 0.0)


def friction_input(
    dt: float, fine: float = 0.05, hold: float = 0.5, v_max: float = 8.0, coarse_hold: float = 5.0
) -> np.ndarray:
    """Staircase for the friction test, one direction: ``fine`` V steps held ``hold`` s up to
    ``v_max``, then levels every 1 V held ``coarse_hold`` s for the Coulomb fit."""
    fine_levels = np.arange(0.0, v_max + 1e-9, fine)
    coarse_levels = np.arange(math.ceil(v_max / 2), v_max + 6.0, 1.0)
    u = [np.full(int(round(hold / dt)), v) for v in fine_levels]
    u += [np.full(int(round(coarse_hold / dt)), v) for v in coarse_levels]
    return np.concatenate(u)


def simulate(
    voltage: np.ndarray, profile: str = "lab", params: AeroParams | None = None, dt: float = 0.002, seed: int = 0
) -> Trace:
    """Apply a voltage sequence (one value per period) to the simulator and record its sensors."""
    env = HalfQuadYawEnv(profile=profile, params=params, dt=dt, reference="step",
                         episode_seconds=(len(voltage) + 1) * dt)  # fmt: skip
    obs, info = env.reset(seed=seed, options={"initial_yaw": 0.0})
    n = len(voltage)
    t = np.arange(n + 1) * dt
    yaw = np.empty(n + 1)
    gyro = np.empty(n + 1)
    volt = np.empty(n + 1)
    yaw[0], gyro[0] = info["measured_yaw"], obs[1]
    vmax = env.plant_params.voltage_limit
    for k, u in enumerate(voltage):
        obs, _, _, _, info = env.step(np.array([u / vmax]))
        volt[k] = info["voltage"]
        yaw[k + 1], gyro[k + 1] = info["measured_yaw"], obs[1]
    volt[n] = volt[n - 1]
    return Trace(t, volt, yaw, gyro)


def record(plant: Any, voltage: np.ndarray, dt: float) -> Trace:
    """Play a voltage program (one value per ``dt``) on any :class:`~halfquad_gym.plant.Plant` and record it.

    The recording of a real Aero (:class:`~halfquad_gym.hardware.HardwarePlant`) in the
    same format as :func:`simulate`.  The plant is first reset at rest where it is
    (no homing); each value is held for ``dt``, i.e. ``dt / plant.dt`` periods.  A device
    is parked afterwards (0 V, amplifiers off, watchdog stopped), so whatever the host
    does next (writing the CSV, fitting) cannot expire the watchdog mid-program.  On a
    device the program runs open loop (:meth:`HardwarePlant.open_loop`): a late host trips
    nothing, and the voltage column is what was in effect over each period (the write in
    effect at its middle, :func:`voltage_in_effect`), not what was meant, so the fits see
    what the Aero saw.

    Parameters
    ----------
    plant : Plant
        A reset-able plant; its period must divide ``dt``.
    voltage : ndarray
        The program, V.
    dt : float
        Its sample time, s.

    Returns
    -------
    Trace
        Yaw from the encoder, at ``dt``; ``yaw`` starts at 0.  The rate is the plant's
        gyro, except on a device whose rate is its card's encoder velocity
        (``rate_source="encoder_velocity"``, as Quanser's Aero 2 driver reads it): that
        channel counts backwards over a window and lags by half of it, so the trace
        keeps no rate column and the fits take the rate from the encoder's counts with
        no delay (:meth:`Trace.rate`); its readings are kept as ``velocity``, for
        :func:`velocity_window`.
    """
    reps = dt / plant.dt
    if abs(reps - round(reps)) > 1e-6 or round(reps) < 1:
        raise ValueError(f"the program's dt={dt!r} s must be a whole number of the plant's periods ({plant.dt!r} s)")
    device = hasattr(plant, "park")
    # a device starts where it comes to rest (no homing: its last reading may predate a park it coasted through)
    plant.reset(None if device else plant.measure()[0], np.random.default_rng(0))
    n = len(voltage)
    yaw, gyro, volt = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    yaw[0], gyro[0] = plant.measure()
    loop = plant.open_loop() if device else contextlib.nullcontext(None)
    with loop as writes:
        t0 = plant.card_time if device else 0.0
        for k, u in enumerate(voltage):
            for _ in range(int(round(reps))):
                volt[k] = plant.apply(float(u))
            yaw[k + 1], gyro[k + 1] = plant.measure()
        if device:  # at once: 0 V, amplifiers off, watchdog stopped until the next reset, before any other work
            plant.park()
    if writes is not None:  # what was in effect over each period, however late the host wrote it
        volt[:n] = voltage_in_effect(writes, t0 + (np.arange(n) + 0.5) * dt)
    volt[n] = volt[n - 1] if n else 0.0
    from_counts = device and getattr(plant.config, "rate_source", None) == "encoder_velocity"
    if from_counts:  # the fits take the rate from the counts; the channel's readings tell its window
        return Trace(np.arange(n + 1) * dt, volt, yaw - yaw[0], None, velocity=gyro)
    return Trace(np.arange(n + 1) * dt, volt, yaw - yaw[0], gyro)


def voltage_in_effect(writes: Sequence[tuple[float, float]], times: np.ndarray) -> np.ndarray:
    """The voltage in effect at each of ``times``: the last write at or before it, 0 V before the first.

    Parameters
    ----------
    writes : sequence of (float, float)
        ``(time, V)`` of every write, in order (:meth:`HardwarePlant.open_loop`'s log).
    times : ndarray
        The instants, on the same clock.
    """
    if not writes:
        return np.zeros(len(times))
    w = np.asarray(writes, dtype=float)
    i = np.searchsorted(w[:, 0], np.asarray(times, dtype=float), side="right") - 1
    return np.where(i >= 0, w[np.maximum(i, 0), 1], 0.0)


# ---------------------------------------------------------------------------
# Estimators
# ---------------------------------------------------------------------------


def velocity_window(traces: Sequence[Trace], resolution: float) -> dict[str, float] | None:
    """The window of a card's encoder velocity, from its readings (the traces' ``velocity``).

    A card that counts its encoder over a window reads whole counts per window: every
    reading is a multiple of ``resolution / window``.  The window is the inverse of the
    largest quantum (in counts/s) that all the nonzero readings are whole multiples of,
    within 0.1 % of a count; the smallest nonzero reading, or a half, a third or a
    quarter of it (when no reading was of one count).

    Parameters
    ----------
    traces : sequence of Trace
        Recordings; those without ``velocity`` are skipped.
    resolution : float
        The encoder's count, rad.

    Returns
    -------
    dict or None
        ``{"velocity_window": s, "quantum": rad/s, "readings": nonzero readings}``; ``None``
        where no trace has readings, fewer than 10 are nonzero, or they are on no such grid
        (a card that times the encoder's edges, say: its rate is then best modelled as the
        gyro's).
    """
    v = [np.asarray(tr.velocity, dtype=float) for tr in traces if tr.velocity is not None]
    if not v or resolution <= 0.0:
        return None
    rates = np.abs(np.concatenate(v)) / resolution  # counts/s
    rates = rates[rates > 1e-9 * max(float(rates.max(initial=0.0)), 1.0)]
    if rates.size < 10:
        return None
    for m in (1, 2, 3, 4):
        quantum = float(rates.min()) / m
        if np.max(np.abs(rates / quantum - np.rint(rates / quantum))) < 1e-3:
            window = 1.0 / quantum
            if not MIN_VELOCITY_WINDOW <= window <= 1.0:
                return None
            return {"velocity_window": window, "quantum": quantum * resolution, "readings": int(rates.size)}
    return None


def rest_bias(trace: Trace, t_on: float) -> float:
    """Gyro offset measured while the plant rests before the first voltage."""
    rest = trace.t < t_on - 1e-9
    return float(np.mean(trace.rate()[rest])) if rest.sum() >= 5 else 0.0


def first_on(trace: Trace) -> float:
    on = np.flatnonzero(np.abs(trace.voltage) > 1e-9)
    if on.size == 0:
        raise ValueError("the trace has no nonzero voltage: not an identification experiment")
    return float(trace.t[on[0]])


#: faster than this, a yaw trace is not the Aero's (whose rates stay below about 10 rad/s), rad/s
MAX_PLAUSIBLE_RATE = 20.0
#: an experiment must move the yaw at least this fast somewhere, rad/s
MIN_MOTION_RATE = 0.05


def check_trace(trace: Trace, experiment: str) -> None:
    """Raise ``ValueError`` naming the problem when ``trace`` is not a run of ``experiment``.

    Checks the voltage program (``free-decay``: a pulse, then at least 1 s at 0 V;
    ``step``: 0 V, then one constant voltage to the end; ``friction``: a one-signed
    staircase of at least 5 levels), that the yaw moved, in the voltage's direction,
    and that its rates are plausible (a yaw column in degrees reads as rates over
    20 rad/s).
    """
    v = np.asarray(trace.voltage)
    on = np.flatnonzero(np.abs(v) > 1e-9)
    what = f"not a {experiment} trace"
    if on.size == 0:
        raise ValueError(f"{what}: the voltage is 0 throughout")
    yaw_rate = np.abs(np.gradient(trace.yaw, trace.t))
    fastest = float(max(yaw_rate.max(), np.abs(trace.gyro).max() if trace.gyro is not None else 0.0))
    if fastest > MAX_PLAUSIBLE_RATE:
        hint = (
            " (the yaw column looks like degrees: pass --yaw-unit deg)" if yaw_rate.max() > MAX_PLAUSIBLE_RATE else ""
        )
        raise ValueError(f"{what}: yaw rates reach {fastest:.0f} rad/s, beyond the Aero's ~10 rad/s{hint}")
    if fastest < MIN_MOTION_RATE:
        raise ValueError(f"{what}: the yaw never moves faster than {MIN_MOTION_RATE} rad/s")
    first, last = int(on[0]), int(on[-1])
    # the Aero turns with the voltage (-2 Kyp u, Kyp < 0): a yaw that runs against it is a sign error
    moved = float(trace.yaw[last] - trace.yaw[max(first - 1, 0)])
    if abs(moved) > 0.05 and math.copysign(1.0, moved) != math.copysign(1.0, float(np.sum(v[on]))):
        raise ValueError(
            f"{what}: the yaw turns against the voltage ({math.degrees(moved):+.0f} deg under "
            f"{float(v[first]):+g} V); flip the sign of the voltage or of the yaw (and gyro) column"
        )
    if experiment == "free-decay":
        if trace.t[-1] - trace.t[last] < 1.0 or last == v.size - 1:
            raise ValueError(f"{what}: it needs at least 1 s at 0 V after the pulse (a coast)")
    elif experiment == "step":
        level = v[first]
        if last != v.size - 1 or not np.allclose(v[first:], level, rtol=1e-6, atol=1e-9):
            raise ValueError(f"{what}: the voltage must step from 0 to one constant value and hold it to the end")
    elif experiment == "friction":
        signs = np.sign(v[on])
        levels = np.unique(np.round(np.abs(v[on]), 9))
        if np.any(signs != signs[0]) or levels.size < 5:
            raise ValueError(f"{what}: it needs a staircase of at least 5 voltage levels of one sign")
    else:
        raise ValueError(f"unknown experiment {experiment!r}; allowed: {list(EXPERIMENTS)}")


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


def simulate_batch(voltage: np.ndarray, params: Sequence[AeroParams], dt: float = 0.002, seed: int = 0,
                   start_yaw: np.ndarray | None = None) -> list[Trace]:  # fmt: skip
    """:func:`simulate` on ``len(params)`` plants at once (one batched plant), each with its own sensor noise,
    from rest at ``start_yaw`` (rad, one per plant; 0 by default)."""
    n = len(params)
    if n < 1:
        raise ValueError("simulate_batch needs at least one AeroParams")
    psi0 = np.zeros(n) if start_yaw is None else np.asarray(start_yaw, dtype=float)
    if psi0.shape != (n,):
        raise ValueError(f"start_yaw must hold one yaw per plant ({n}), got shape {psi0.shape}")
    plant = SimulatedPlant(params[0], dt, num=n)
    plant.reset(psi0, np.random.default_rng(seed), params=list(params))
    m = len(voltage)
    yaw, gyro, volt = np.empty((m + 1, n)), np.empty((m + 1, n)), np.empty((m + 1, n))
    yaw[0], gyro[0] = plant.measure()
    for k, u in enumerate(np.asarray(voltage, dtype=float)):
        volt[k] = plant.apply(np.full(n, u))
        yaw[k + 1], gyro[k + 1] = plant.measure()
    volt[m] = volt[m - 1] if m else 0.0
    t = np.arange(m + 1) * dt
    return [Trace(t, volt[:, i].copy(), yaw[:, i].copy(), gyro[:, i].copy()) for i in range(n)]


def guide_free_decay(params: AeroParams, seed: int = 0) -> dict[str, Any]:
    """The guide's free-decay test on a plant: a short pulse to about 0.56 rad/s, then coasting."""
    u = free_decay_input(0.002, pulse_v=GUIDE_PULSE[0], width=GUIDE_PULSE[1])
    return identify_free_decay(simulate(u, params=params, dt=0.002, seed=seed), params.Jy)


#: the identification experiments, by name
EXPERIMENTS = ("free-decay", "step", "friction")
