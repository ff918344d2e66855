"""Yaw setpoints: steps, the lab's square wave, random step sequences and sines.

A reference object is a frozen description; :meth:`build` turns it, with a seeded
generator, into a :class:`Schedule` for one episode.  Every schedule has the same
form, a piecewise-constant level plus a sine::

    r(t) = levels[k] + amplitude * sin(2 pi frequency t + phase),  times[k] <= t < times[k+1]

so the single and the vector environment evaluate every kind of reference the same
way.  Angles are in radians, times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Schedule",
    "BatchSchedule",
    "Step",
    "LabSquare",
    "RandomSteps",
    "Sine",
    "REFERENCES",
    "make_reference",
]

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Schedule:
    """One episode's setpoint.

    Attributes
    ----------
    times : ndarray
        Start times of the levels, s; ``times[0] == 0`` and strictly increasing.
    levels : ndarray
        Constant part of the reference in each interval, rad.
    amplitude, frequency, phase : float
        Sine added to the levels: rad, Hz, rad.
    initial_yaw : float
        Yaw at which the plant starts at rest, rad.
    """

    times: np.ndarray
    levels: np.ndarray
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    initial_yaw: float = 0.0

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        lv = np.asarray(self.levels, dtype=float)
        if t.ndim != 1 or t.shape != lv.shape or t.size == 0:
            raise ValueError("Schedule needs 1-D times and levels of the same, nonzero length")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
            raise ValueError("Schedule.times must start at 0 and increase strictly")
        if not (np.all(np.isfinite(lv)) and np.isfinite(self.amplitude) and np.isfinite(self.initial_yaw)):
            raise ValueError("Schedule values must be finite")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "levels", lv)

    def segment(self, t):
        """Index of the level active at time(s) ``t``."""
        return np.searchsorted(self.times, t, side="right") - 1

    def value(self, t):
        """Reference at time(s) ``t``, rad."""
        t = np.asarray(t, dtype=float)
        r = self.levels[np.maximum(self.segment(t), 0)]
        if self.amplitude != 0.0:
            r = r + self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)
        return r

    def sample(self, dt: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference and level index at ``t = k dt`` for ``k = 0 .. n_steps``."""
        t = np.arange(n_steps + 1) * dt
        # guard against k*dt landing a hair before a switch time
        seg = np.maximum(self.segment(t + 1e-9 * dt), 0)
        r = self.levels[seg]
        if self.amplitude != 0.0:
            r = r + self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)
        return r, seg


class BatchSchedule:
    """Many schedules evaluated together, each at its own time (vector environment)."""

    def __init__(self, n: int, max_segments: int = 64) -> None:
        self.times = np.full((n, max_segments), np.inf)
        self.levels = np.zeros((n, max_segments))
        self.amplitude = np.zeros(n)
        self.frequency = np.zeros(n)
        self.phase = np.zeros(n)
        self._rows = np.arange(n)

    def set(self, i: int, s: Schedule) -> None:
        """Load schedule ``s`` into row ``i``."""
        k = len(s.times)
        if k >= self.times.shape[1]:
            raise ValueError(f"reference has {k} segments; at most {self.times.shape[1] - 1} are supported")
        self.times[i] = np.inf
        self.times[i, :k] = s.times
        self.levels[i] = s.levels[-1]
        self.levels[i, :k] = s.levels
        self.amplitude[i], self.frequency[i], self.phase[i] = s.amplitude, s.frequency, s.phase

    def segment(self, t: np.ndarray, dt: float) -> np.ndarray:
        """Level index of each row at its time ``t`` (times on the ``dt`` grid)."""
        return (self.times <= (t + 1e-9 * dt)[:, None]).sum(axis=1) - 1

    def advance(self, seg: np.ndarray, t: np.ndarray, dt: float) -> np.ndarray:
        """Level index one grid step after ``seg``: levels are held longer than ``dt``."""
        nxt = self.times[self._rows, np.minimum(seg + 1, self.times.shape[1] - 1)]
        return seg + (nxt <= t + 1e-9 * dt)

    def value(self, t: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Reference of each row at its time ``t`` and level ``seg``, rad."""
        r = self.levels[self._rows, seg]
        if np.any(self.amplitude != 0.0):
            r = r + self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)
        return r


def _check(name: str, value: float, lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False) -> None:
    if not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if (value <= lo if open_lo else value < lo) or value > hi:
        raise ValueError(f"{name}={value!r} is out of range; allowed {'(' if open_lo else '['}{lo}, {hi}]")


@dataclass(frozen=True)
class Step:
    """A single step from rest: ``initial`` before ``time``, ``final`` after (rad, s)."""

    final: float = 45 * DEG
    initial: float = 0.0
    time: float = 0.0

    def __post_init__(self) -> None:
        _check("Step.final", self.final)
        _check("Step.initial", self.initial)
        _check("Step.time", self.time, 0.0)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        if self.time > 0.0:
            return Schedule(np.array([0.0, self.time]), np.array([self.initial, self.final]), initial_yaw=self.initial)
        return Schedule(np.array([0.0]), np.array([self.final]), initial_yaw=self.initial)


@dataclass(frozen=True)
class LabSquare:
    """The lab guide's test: -amplitude for 0 <= t < half_period, +amplitude until 2 half_periods, ...

    The plant starts at rest at ``-amplitude``; the scored step is the one at
    ``t = half_period`` (10 s by default: -45 deg to +45 deg).
    """

    amplitude: float = 45 * DEG
    half_period: float = 10.0

    def __post_init__(self) -> None:
        _check("LabSquare.amplitude", self.amplitude, 0.0, open_lo=True)
        _check("LabSquare.half_period", self.half_period, 0.0, open_lo=True)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        n = max(1, int(math.ceil(duration / self.half_period)) + 1)
        times = np.arange(n) * self.half_period
        levels = np.where(np.arange(n) % 2 == 0, -self.amplitude, self.amplitude)
        return Schedule(times, levels.astype(float), initial_yaw=-self.amplitude)


@dataclass(frozen=True)
class RandomSteps:
    """Random step sequence, the training default.

    Each new level is the previous one plus a step of random sign whose magnitude is
    uniform in ``[min_step, max_step]`` (rad), reflected into ``[-max_angle,
    max_angle]``; each level is held for a time uniform in ``[min_hold, max_hold]``
    (s).  The plant starts at rest at a yaw uniform in ``[-max_angle, max_angle]``.
    """

    min_step: float = 5 * DEG
    max_step: float = 180 * DEG
    max_angle: float = 180 * DEG
    min_hold: float = 4.0
    max_hold: float = 8.0

    def __post_init__(self) -> None:
        _check("RandomSteps.min_step", self.min_step, 0.0)
        _check("RandomSteps.max_step", self.max_step, self.min_step)
        _check("RandomSteps.max_angle", self.max_angle, 0.0, open_lo=True)
        _check("RandomSteps.min_hold", self.min_hold, 0.0, open_lo=True)
        _check("RandomSteps.max_hold", self.max_hold, self.min_hold)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        yaw0 = rng.uniform(-self.max_angle, self.max_angle)
        times, levels = [0.0], []
        level = yaw0
        while True:
            step = rng.uniform(self.min_step, self.max_step) * rng.choice([-1.0, 1.0])
            level = level + step
            # reflect into [-max_angle, max_angle]
            span = 2.0 * self.max_angle
            y = (level + self.max_angle) % (2.0 * span)
            level = (2.0 * span - y if y > span else y) - self.max_angle
            levels.append(level)
            nxt = times[-1] + rng.uniform(self.min_hold, self.max_hold)
            if nxt >= duration:
                break
            times.append(nxt)
        return Schedule(np.array(times), np.array(levels), initial_yaw=yaw0)


@dataclass(frozen=True)
class Sine:
    """A sinusoidal setpoint ``offset + amplitude sin(2 pi frequency t)``, starting at rest at ``offset``."""

    amplitude: float = 45 * DEG
    frequency: float = 0.1
    offset: float = 0.0

    def __post_init__(self) -> None:
        _check("Sine.amplitude", self.amplitude)
        _check("Sine.frequency", self.frequency, 0.0)
        _check("Sine.offset", self.offset)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        return Schedule(np.array([0.0]), np.array([self.offset]), self.amplitude, self.frequency, 0.0, self.offset)


Reference = Step | LabSquare | RandomSteps | Sine

#: Reference names accepted by the environments.
REFERENCES: dict[str, type] = {
    "random_steps": RandomSteps,
    "step": Step,
    "sine": Sine,
    "lab_square": LabSquare,
}


def make_reference(spec: str | Reference) -> Reference:
    """A reference object from a name in :data:`REFERENCES` or an object with ``build``."""
    if isinstance(spec, str):
        if spec not in REFERENCES:
            raise ValueError(f"unknown reference {spec!r}; valid names: {sorted(REFERENCES)}")
        return REFERENCES[spec]()
    if not callable(getattr(spec, "build", None)):
        raise ValueError(
            f"reference must be one of {sorted(REFERENCES)} or an object with build(rng, duration), got {spec!r}"
        )
    return spec
