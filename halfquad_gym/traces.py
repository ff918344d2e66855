"""Recorded and simulated experiments: a :class:`Trace`, and its CSV form.

The CSV has the columns ``t`` (s), ``voltage`` (V) and ``yaw`` (rad, or degrees with
``yaw_unit="deg"``), and optionally ``gyro`` (rad/s), ``reference`` and ``velocity``
(rad/s: a card's encoder velocity, kept for its window, never fitted).
:mod:`halfquad_gym.identify` fits traces; ``halfquad identify --csv`` reads them.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .fileio import atomic_write_text

__all__ = ["Trace", "REQUIRED", "OPTIONAL", "RATE_WINDOW", "encoder_rate", "load_csv", "save_csv"]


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
            raise ValueError(f"{path}: empty file; expected a header with columns {list(REQUIRED)} (optional "
                             f"{list(OPTIONAL)})") from None  # fmt: skip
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
