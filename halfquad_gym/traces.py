"""Recorded and simulated experiments: a :class:`Trace`, and its CSV form.

The CSV has the columns ``t`` (s), ``voltage`` (V) and ``yaw`` (rad, or degrees with
``yaw_unit="deg"``), and optionally ``gyro`` (rad/s), ``reference`` and ``velocity``
(rad/s: a card's encoder velocity, kept for its window, never fitted).
:mod:`halfquad_gym.identify` fits traces; ``halfquad identify --csv`` reads them.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .fileio import atomic_write_text
from .params import MIN_VELOCITY_WINDOW

__all__ = [
    "Trace",
    "REQUIRED",
    "OPTIONAL",
    "RATE_WINDOW",
    "encoder_rate",
    "load_csv",
    "save_csv",
    "velocity_window",
    "rest_bias",
    "first_on",
    "check_trace",
    "MAX_PLAUSIBLE_RATE",
    "MIN_MOTION_RATE",
    "EXPERIMENTS",
]


@dataclass
class Trace:
    """A recorded or simulated experiment: time (s), voltage (V), yaw (rad), gyro (rad/s).

    ``velocity`` (rad/s) is a card's encoder velocity where the device read its rate
    there: the fits take the rate from the encoder instead (:meth:`rate`), and
    :func:`~halfquad_gym.identify.velocity_window` reads the channel's window off it.
    """

    t: np.ndarray
    voltage: np.ndarray
    yaw: np.ndarray
    gyro: np.ndarray | None = None
    reference: np.ndarray | None = None
    velocity: np.ndarray | None = None

    def rate(self) -> np.ndarray:
        """The yaw rate: the gyro if recorded, else the yaw's derivative by :func:`encoder_rate`.

        From an encoder, the derivative keeps its counts' resolution without a card's
        delay: a card's velocity channel counts backwards in time over a window, so it
        lags by half of it; a fit centred on each sample does not.
        """
        if self.gyro is not None:
            return self.gyro
        return encoder_rate(self.t, self.yaw)


#: the window of :func:`encoder_rate`, s: 25 samples at 500 Hz (an Aero 2's 4096 counts/rev move one count per
#: window at 0.03 rad/s), short beside the plants' time constants (an Aero 2's rotor lag is 0.16 s).  On the
#: simulated Aero 1 and Aero 2 cards (tests/test_excitation.py), 0.05 s and 0.1 s both left 15 of 20 identified
#: fields inside their 95 % bootstrap intervals, and 0.05 s found the Aero 1's damping closer (-0.1 % against
#: -0.5 %); a 20 ms difference biased that damping by 8 %, and a 4 ms one by a factor of 2.3
RATE_WINDOW = 0.05


def encoder_rate(t: np.ndarray, y: np.ndarray, window: float | None = None) -> np.ndarray:
    """The derivative of an evenly sampled yaw (an encoder's, quantised): at each sample the slope of a
    quadratic fitted over ``window`` s centred on it (a Savitzky-Golay derivative, ``scipy.signal``), with
    no delay; near the ends the fit covers the first or last window.  ``window`` defaults to :data:`RATE_WINDOW`.
    """
    from scipy.signal import savgol_filter

    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.size < 3:
        raise ValueError(f"a rate needs at least 3 samples, got {t.size}")
    dt = float(np.median(np.diff(t)))
    half = max(1, int(round((RATE_WINDOW if window is None else window) / (2.0 * dt))))
    n = min(2 * half + 1, t.size if t.size % 2 else t.size - 1)
    return savgol_filter(y, n, min(2, n - 1), deriv=1, delta=dt)


REQUIRED = ("t", "voltage", "yaw")
#: the optional columns, in :class:`Trace`'s order (rad/s, rad, rad/s)
OPTIONAL = ("gyro", "reference", "velocity")


def load_csv(path: str | Path, yaw_unit: str = "rad") -> Trace:
    """Read a recorded experiment; a malformed file raises ``ValueError`` naming the problem.

    ``yaw_unit="deg"`` reads the yaw (and the gyro, the reference and the velocity) in
    degrees (and deg/s) and converts them to radians.
    """
    if yaw_unit not in ("rad", "deg"):
        raise ValueError(f"yaw_unit must be 'rad' or 'deg', got {yaw_unit!r}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such CSV file: {path}")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(
                f"{path}: empty file; expected a header with columns {list(REQUIRED)} (optional {list(OPTIONAL)})"
            ) from None
        rows = list(reader)
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; required {list(REQUIRED)}, optional {list(OPTIONAL)}")
    cols: dict[str, np.ndarray] = {}
    for name in (*REQUIRED, *OPTIONAL):
        if name not in header:
            continue
        j = header.index(name)
        vals = []
        for i, row in enumerate(rows, start=2):
            try:
                vals.append(float(row[j]))
            except (ValueError, IndexError):
                raise ValueError(f"{path}: line {i}, column {name!r}: not a number ({row[j : j + 1]})") from None
        a = np.array(vals)
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0]) + 2
            raise ValueError(f"{path}: column {name!r} has NaN or inf (line {bad})")
        cols[name] = a
    if cols["t"].size < 10:
        raise ValueError(f"{path}: needs at least 10 samples, got {cols['t'].size}")
    if np.any(np.diff(cols["t"]) <= 0):
        bad = int(np.flatnonzero(np.diff(cols["t"]) <= 0)[0]) + 3
        raise ValueError(f"{path}: column 't' must increase strictly (line {bad})")
    if yaw_unit == "deg":
        for k in ("yaw", *OPTIONAL):
            if k in cols:
                cols[k] = np.radians(cols[k])
    return Trace(cols["t"], cols["voltage"], cols["yaw"], *(cols.get(k) for k in OPTIONAL))


def save_csv(trace: Trace, path: str | Path) -> None:
    """Write a trace in the documented CSV format, atomically."""
    extra = [(name, col) for name in OPTIONAL if (col := getattr(trace, name)) is not None]
    lines = [",".join(["t,voltage,yaw", *(name for name, _ in extra)])]
    for k in range(trace.t.size):
        row = f"{trace.t[k]:.6f},{trace.voltage[k]:.17g},{trace.yaw[k]:.17g}"
        lines.append("".join([row, *(f",{col[k]:.17g}" for _, col in extra)]))
    atomic_write_text(path, "\n".join(lines) + "\n")


# ---------------------------------------------------------------------------
# Experiments on the simulator
# ---------------------------------------------------------------------------


# --------------------------------------------------------------------------- what a recording shows
#: the identification experiments, by name
EXPERIMENTS = ("free-decay", "step", "friction")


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
