"""Identification programs sized to the Aero at hand, so that every experiment stays well inside the safety limits.

The lab guide's programs (a 24 V pulse for 3 s, steps of 20 V for 4 s, a staircase to 13 V
held 5 s a level) were sized for its Aero 1, whose damping (``tau = Jy / Dy = 1 s``) caps the
yaw rate near 5 rad/s.  An Aero 2 has a tenth of that damping: the same voltages spin it ten
times faster, through the hardware's rate trip (``HardwareConfig.max_rate_deg``).  So the
experiments are sized from what the plant shows, one after the other:

1. **A probe** (:func:`probe_input`): 8 V for 0.5 s, then a coast, safe on any Aero (at
   twice an Aero 2's thrust it peaks at 106 deg/s, a quarter of the trip).  Its peak rate
   gives an upper estimate of the thrust per volt (:func:`probe_plant`: the longest lag
   considered, no damping, no friction: the fastest plant that could have shown that rate),
   and its coast the deceleration.
2. **The free-decay pulse** on that plant: the guide's 24 V, for as long as the rate stays
   within the budget (at most the guide's 3 s), and a coast long enough for the rate to
   decay to a third of its peak at the probe's deceleration.
3. **The steps** on the plant with the free-decay's damping: the guide's 20, 12 and 6 V for
   its 4 s, or lower voltages in the same ratio where the budget needs them, and never below
   three times the free decay's Coulomb voltage (between that and the top, evenly on a log
   scale), where stick-slip would blur the thrust.
4. **The staircase** on the plant with the steps' thrust: its fine levels up to the highest
   top voltage within the budget, and the coarse levels (steady rates, for the Coulomb fit)
   only where the damping brings the rate to rest within their hold; on an Aero 2 it never
   does, and the Coulomb friction comes from the step tests instead.

Each program is checked by simulating it (:func:`halfquad_gym.recording.simulate`, the exact
plant) on the conservative plant known at that point: its largest rate must stay within
``budget`` (:data:`RATE_BUDGET_FRACTION` of the rate trip).  On the guide's Aero (``lab``)
the staircase is the guide's own, while the pulse lasts about 1 s instead of 3 s and the
steps are 14.6, 9.4 and 6.1 V instead of 20, 12 and 6 V: the conservative plant's margins.
On an Aero 2 the steps are about 4.1, 3.1 and 2.3 V and the staircase stops at 2.5 V.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from . import identify as ident
from .params import AeroParams
from .recording import simulate
from .traces import Trace

__all__ = [
    "free_decay_input",
    "step_input",
    "friction_input",
    "GUIDE_PULSE",
    "guide_free_decay",
    "RATE_BUDGET_FRACTION",
    "PROBE",
    "probe_input",
    "probe_plant",
    "peak_rate",
    "sized_programs",
    "coulomb_volts",
    "pulse_thrust",
    "known_after",
    "Program",
]

# --------------------------------------------------------------------------- the programs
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


def guide_free_decay(params: AeroParams, seed: int = 0) -> dict[str, Any]:
    """The guide's free-decay test on a plant: a short pulse to about 0.56 rad/s, then coasting."""
    u = free_decay_input(0.002, pulse_v=GUIDE_PULSE[0], width=GUIDE_PULSE[1])
    return ident.identify_free_decay(simulate(u, params=params, dt=0.002, seed=seed), params.Jy)


# --------------------------------------------------------------------------- their sizing
#: an experiment's largest yaw rate on the plant known so far, as a fraction of the rate trip
RATE_BUDGET_FRACTION = 0.65
#: the probe: volts, start (s), width (s), length (s)
PROBE = (8.0, 0.5, 0.5, 2.5)
#: the longest rotor lag the probe's thrust estimate allows for, s (an Aero 2's is about 0.16 s)
PROBE_LAG = 0.25
#: a program: (name, voltages, sample time)
Program = tuple[str, np.ndarray, float]
#: the step test's voltages, V (the guide's 20 V, and two that separate thrust from friction)
STEP_VOLTS = (20.0, 12.0, 6.0)


def probe_input(dt: float = 0.002) -> np.ndarray:
    """The probe's voltage: :data:`PROBE`."""
    volts, t_on, width, T = PROBE
    return free_decay_input(dt, pulse_v=volts, t_on=t_on, width=width, T=T)


def _quiet(p: AeroParams) -> AeroParams:
    """``p`` with ideal sensors: the simulated rate is the true rate."""
    return replace(p, gyro_noise_std=0.0, gyro_bias_std=0.0, encoder_counts=0)


def probe_plant(trace: Trace, base: AeroParams) -> tuple[AeroParams, float]:
    """The fastest plant that could have answered the probe so, and the probe's deceleration in its coast.

    The thrust per volt ``b = 2 |Kyp| / Jy`` from the peak rate ``w`` after ``V`` for ``t``
    s through a lag ``T`` (:data:`PROBE_LAG`): ``w = b V (t - T (1 - e^(-t/T)))`` with no
    damping and no friction, which both only slow the yaw; so this ``b`` is at least what
    the yaw's answer needs.  Returns that plant (``base`` with this ``Kyp``, no damping,
    friction or lag) and the mean deceleration of the coast, rad/s^2.
    """
    volts, t_on, width, _ = PROBE
    rate = trace.rate()
    w = rate - float(np.median(rate[trace.t < t_on]))
    off = trace.t >= t_on + width
    peak = float(np.max(np.abs(w)))
    if peak < ident.MIN_MOTION_RATE:
        raise ValueError(
            f"the probe ({volts:g} V for {width:g} s) did not move the yaw (peak {peak:.3f} rad/s): check the "
            "amplifiers, the motor wiring and the rate channel (halfquad check --hardware)"
        )
    t_eff = width - PROBE_LAG * (1.0 - math.exp(-width / PROBE_LAG))
    b = peak / (volts * t_eff)
    kyp = -math.copysign(1.0, float(w[np.argmax(np.abs(w))])) * b * base.Jy / 2.0
    at_peak = int(np.argmax(np.abs(w)))
    coast = off & (np.arange(w.size) >= at_peak)
    i = np.flatnonzero(coast)
    drop = float(np.abs(w[i[0]]) - np.abs(w[i[-1]])) if i.size > 1 else 0.0
    decel = max(drop / max(float(trace.t[i[-1]] - trace.t[i[0]]), 1e-9), 1e-3) if i.size > 1 else 1e-3
    fast = replace(
        base,
        Kyp=kyp,
        Dy=0.0,
        coulomb_friction=0.0,
        static_friction=0.0,
        thrust_lag=0.0,
        thrust_rolloff=0.0,
        voltage_deadzone=0.0,
    )
    return fast, decel


def peak_rate(voltage: np.ndarray, params: AeroParams, dt: float) -> float:
    """The largest |yaw rate| of ``params`` under ``voltage`` from rest (exact simulator, ideal sensors), rad/s."""
    return float(np.max(np.abs(simulate(voltage, params=_quiet(params), dt=dt).rate())))


def _largest(
    candidates: Sequence[Any], make: Callable[[Any], np.ndarray], plant: AeroParams, dt: float, budget: float
) -> Any | None:
    """The first candidate (they run from the largest down) whose program stays within ``budget``."""
    for c in candidates:
        if peak_rate(make(c), plant, dt) <= budget:
            return c
    return None


def pulse_thrust(trace: Trace, fit: Mapping[str, Any], Jy: float) -> float:
    """The thrust per volt ``b = 2 |Kyp| / Jy`` from a free decay's pulse and its fit, rad/s^2 per V.

    From the rate the pulse reached: ``w0 = (b V - fc/Jy) (1 - e^(-a t)) / a`` (``a = Dy/Jy``);
    a rotor lag only lowers ``w0``, so this errs low by about the lag over the pulse's length.
    """
    on = np.flatnonzero(np.abs(trace.voltage) > 1e-9)
    volts = float(np.abs(trace.voltage[on[0]]))
    width = float(trace.t[min(on[-1] + 1, trace.t.size - 1)] - trace.t[on[0]])
    a, fc_rate = float(fit["Dy"]) / Jy, float(fit.get("coulomb_friction", 0.0)) / Jy
    rise = -math.expm1(-a * width) / a if a > 0 else width
    return (float(fit["w0"]) / rise + fc_rate) / volts


def coulomb_volts(fit: Mapping[str, Any], Jy: float, thrust: float) -> float:
    """The voltage whose thrust equals a free decay's Coulomb friction, V (``thrust`` from :func:`pulse_thrust`)."""
    return float(fit.get("coulomb_friction", 0.0)) / Jy / thrust if thrust > 0 else 0.0


def sized_programs(
    kind: str,
    known: AeroParams,
    budget: float,
    decel: float = 1.0,
    friction_volts: float = 0.0,
    steady_levels: bool = True,
) -> list[Program]:
    """An experiment's programs, sized on the plant ``known`` so far to keep its rate within ``budget``.

    Parameters
    ----------
    kind : str
        ``free-decay``, ``step`` or ``friction``.
    known : AeroParams
        The conservative plant known so far: :func:`probe_plant`'s for the free decay, with
        the free decay's damping for the steps, with the steps' thrust for the staircase
        (:func:`known_after`).
    budget : float
        The largest rate allowed, rad/s.
    decel : float
        The probe's coast deceleration, rad/s^2 (the free decay's coast is sized on it).
    friction_volts : float
        The Coulomb friction as a voltage (:func:`coulomb_volts`): no step goes below three
        times it (or below 1.2 times where the budget allows no more).
    steady_levels : bool
        The staircase's coarse levels, held 5 s each for the Coulomb fit, where the damping
        lets the rate settle within them; ``False`` leaves them out (the Coulomb friction then
        comes from the steps, as on an Aero 2): 100 s less on an Aero 1 (``--programs short``).

    Returns
    -------
    list of Program
    """
    if not budget > 0:
        raise ValueError(f"budget must be a positive rate, rad/s, got {budget!r}")
    if kind == "free-decay":
        dt = 0.002
        widths = [3.0 * 0.85**k for k in range(30) if 3.0 * 0.85**k >= 0.05]
        width = _largest(widths, lambda w: free_decay_input(dt, width=w, T=1.0 + w + 0.1), known, dt, budget)
        if width is None:
            raise ValueError(f"even a 24 V pulse of 0.05 s exceeds the rate budget of {budget:.2f} rad/s")
        peak = peak_rate(free_decay_input(dt, width=width, T=1.0 + width + 0.1), known, dt)
        coast = min(30.0, max(7.0 - width, 1.5 * 0.63 * peak / decel))  # to a third of the peak, with margin
        return [("free-decay", free_decay_input(dt, width=width, T=1.0 + width + coast), dt)]
    if kind == "step":
        dt = 0.002

        def worst(volts: Sequence[float]) -> float:
            return max(peak_rate(step_input(dt, v), known, dt) for v in volts)

        # the guide's 4 s steps, their voltages scaled down together until within the budget ...
        scale = next((x for x in (0.9**k for k in range(60)) if worst([x * STEP_VOLTS[0]]) <= budget), None)
        if scale is None:
            raise ValueError(f"no step of {STEP_VOLTS[0] * 0.9**59:.2g} V stays within the rate budget")
        volts = [scale * v for v in STEP_VOLTS]
        # ... but each well above the friction (three times the free decay's Coulomb voltage), or the yaw
        # sticks; between that floor and the top, evenly on a log scale
        floor = 3.0 * friction_volts
        if volts[-1] < floor:
            top = volts[0]
            floor = min(floor, top / 1.5)
            if floor < 1.2 * friction_volts:
                raise ValueError(
                    f"the rate budget ({budget:.2f} rad/s) allows steps of {top:.2f} V at most, too close "
                    f"to the friction ({floor / 3:.2f} V) to identify the thrust gain"
                )
            volts = [top, math.sqrt(top * floor), floor]
        return [(f"step_{v:.3g}V", step_input(dt, v), dt) for v in volts]
    if kind == "friction":
        dt = 0.01
        coarse = steady_levels and known.Dy > 0 and 3.0 * known.Jy / known.Dy <= 5.0  # steady within a 5 s hold
        tops = [8.0 - 0.5 * k for k in range(15)]  # 8 V down to 1 V

        def staircase(top: float, with_coarse: bool = coarse) -> np.ndarray:
            u = friction_input(dt, v_max=top)
            return u if with_coarse else u[: int(round(top / 0.05 + 1)) * int(round(0.5 / dt))]

        highest: float | None = _largest(tops, staircase, known, dt, budget)
        if highest is None and coarse:
            coarse = False
            highest = _largest(tops, staircase, known, dt, budget)
        if highest is None:
            raise ValueError(f"no staircase up to 1 V stays within the rate budget of {budget:.2f} rad/s")
        u = staircase(highest)
        return [("friction_up", u, dt), ("friction_down", -u, dt)]
    raise ValueError(f"unknown experiment {kind!r}; allowed: {list(ident.EXPERIMENTS)}")


def known_after(kind: str, known: AeroParams, fit: Mapping[str, Any], thrust: float | None = None) -> AeroParams:
    """The conservative plant for sizing the next experiment, after ``kind``'s fit.

    After the free decay: its damping, half its Coulomb friction (friction only slows the
    yaw; half of it, for the error of its estimate) and, given the pulse's ``thrust``
    (:func:`pulse_thrust`), 25 % more than that (the probe's thrust otherwise).  After the
    steps: their thrust gain (with 5 % more), and half their Coulomb friction as static
    friction too, the earliest breakaway.
    """
    if kind == "free-decay":
        fc = 0.5 * float(fit.get("coulomb_friction", 0.0))
        kyp = known.Kyp if thrust is None else math.copysign(1.25 * thrust * known.Jy / 2.0, known.Kyp)
        return replace(known, Dy=float(fit["Dy"]), Kyp=kyp, coulomb_friction=fc, static_friction=fc)
    if kind == "step":
        fc = 0.5 * float(fit.get("coulomb_friction_step", known.coulomb_friction))
        return replace(known, Kyp=1.05 * float(fit["Kyp"]), coulomb_friction=fc, static_friction=fc, thrust_lag=0.0)
    return known
