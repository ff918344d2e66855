"""The reference: the yaw setpoint r(t), drawn from a schedule (steps, the lab's square wave, random steps, sines).

Two words, one idea each.  The *reference* is the setpoint signal itself, in rad: what
``info["reference"]``, the traces' ``reference`` column and the metrics hold.  A
*schedule* is how an episode's reference is made: a schedule kind (:data:`SCHEDULES`:
:class:`Step`, :class:`LabSquare`, :class:`RandomSteps`, :class:`Sine`, :class:`Ramp`,
or an object of your own with ``build``) is a frozen description, given to the
environments as ``schedule=`` (``reference=`` in 0.4); :meth:`build` turns it, with a seeded
generator, into a :class:`Schedule` for one episode, and :func:`draw_schedules` into a
:class:`ScheduleBatch` for many episodes at once, each from its own random stream
(:mod:`halfquad_gym.streams`; the built-in references draw a whole batch with a few
numpy calls, and a single environment draws its episode as a batch of one).  Every schedule has the same
form, a piecewise-constant level plus a sine:

    r(t) = levels[k] + amplitude * sin(2 pi frequency t + phase),  times[k] <= t < times[k+1]

so the single and the vector environment evaluate every kind of schedule the same
way.  Angles are in radians, times in seconds.  (The random stream that schedules draw
from keeps its name, ``"reference"``, so that every episode draws what it drew in 0.4.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .deprecation import renamed_attributes
from .streams import Episodes
from .units import DEG

__all__ = [
    "Schedule",
    "ScheduleBatch",
    "draw_schedules",
    "ScheduleTracker",
    "Step",
    "LabSquare",
    "RandomSteps",
    "Sine",
    "Ramp",
    "ScheduleKind",
    "SCHEDULES",
    "make_schedule",
]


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
    slope : float
        Ramp added to the levels, ``slope * t``, rad/s.
    """

    times: np.ndarray
    levels: np.ndarray
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    initial_yaw: float = 0.0
    slope: float = 0.0

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        lv = np.asarray(self.levels, dtype=float)
        if t.ndim != 1 or t.shape != lv.shape or t.size == 0:
            raise ValueError("Schedule needs 1-D times and levels of the same, nonzero length")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
            raise ValueError("Schedule.times must start at 0 and increase strictly")
        if not (
            np.all(np.isfinite(lv))
            and np.isfinite(self.amplitude)
            and np.isfinite(self.initial_yaw)
            and np.isfinite(self.slope)
        ):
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
        if self.slope != 0.0:
            r = r + self.slope * t
        return r

    def sample(self, dt: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference and level index at ``t = k dt`` for ``k = 0 .. n_steps`` (:meth:`ScheduleBatch.sample`)."""
        r, seg = ScheduleBatch.of([self]).sample(dt, n_steps)
        return r[0], seg[0]


@dataclass(frozen=True)
class ScheduleBatch:
    """``n`` schedules as arrays: row ``i`` is one episode's :class:`Schedule`.

    Attributes
    ----------
    times : ndarray, shape (n, K)
        Start times of the levels, s; each row starts at 0, increases strictly and is
        padded with ``inf``.
    levels : ndarray, shape (n, K)
        Levels, rad; each row padded with its last level.
    amplitude, frequency, phase, initial_yaw, slope : ndarray, shape (n,)
        As in :class:`Schedule` (``slope`` 0 if omitted).
    """

    times: np.ndarray
    levels: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray
    initial_yaw: np.ndarray
    slope: np.ndarray | None = None

    def __post_init__(self) -> None:
        t, lv = np.asarray(self.times, dtype=float), np.asarray(self.levels, dtype=float)
        if t.ndim != 2 or t.shape != lv.shape or t.shape[1] == 0:
            raise ValueError(f"ScheduleBatch needs 2-D times and levels of one shape, got {t.shape} and {lv.shape}")
        n = t.shape[0]
        if self.slope is None:
            object.__setattr__(self, "slope", np.zeros(n))
        names = ("amplitude", "frequency", "phase", "initial_yaw", "slope")
        cols = {k: np.asarray(getattr(self, k), dtype=float) for k in names}
        for k, v in cols.items():
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(f"ScheduleBatch.{k} must hold {n} finite values")
        with np.errstate(invalid="ignore"):  # inf - inf past the last level
            gaps = np.diff(t, axis=1)
        live = np.isfinite(t)
        if np.any(t[:, 0] != 0.0) or np.any(live[:, 1:] & ~live[:, :-1]) or np.any(live[:, 1:] & ~(gaps > 0)):
            raise ValueError("ScheduleBatch.times rows must start at 0, increase strictly, then hold only inf")
        if not np.all(np.isfinite(lv)):
            raise ValueError("ScheduleBatch.levels must be finite")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "levels", lv)
        for k, v in cols.items():
            object.__setattr__(self, k, v)

    def __len__(self) -> int:
        return self.times.shape[0]

    @classmethod
    def of(cls, schedules: list[Schedule]) -> ScheduleBatch:
        """Pack single schedules."""
        k = max(len(s.times) for s in schedules)
        n = len(schedules)
        times, levels = np.full((n, k), np.inf), np.empty((n, k))
        for i, s in enumerate(schedules):
            m = len(s.times)
            times[i, :m] = s.times
            levels[i, :m] = s.levels
            levels[i, m:] = s.levels[-1]

        def col(name):
            return np.array([getattr(s, name) for s in schedules], dtype=float)

        return cls(times, levels, col("amplitude"), col("frequency"), col("phase"), col("initial_yaw"), col("slope"))

    def sample(self, dt: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Each row's setpoint (rad) and level index at ``t = k dt`` for ``k = 0 .. n_steps``:
        two ``(n, n_steps + 1)`` arrays.

        The one setpoint sampler: the single environment's episode, the JAX
        environment's bank, and the vector environment's level tracker
        (:class:`ScheduleTracker`, which counts the same times of the same grid) agree.
        """
        t = np.arange(n_steps + 1) * dt
        # guard against k*dt landing a hair before a switch time
        grid = t + 1e-9 * dt
        seg = np.stack([np.searchsorted(row, grid, side="right") - 1 for row in self.times])
        seg = np.maximum(seg, 0)
        r = np.take_along_axis(self.levels, seg, axis=1)
        amplitude = self.amplitude[:, None]
        if np.any(amplitude != 0.0):
            r = r + amplitude * np.sin(2.0 * math.pi * self.frequency[:, None] * t + self.phase[:, None])
        slope = np.zeros_like(amplitude) if self.slope is None else self.slope[:, None]
        if np.any(slope != 0.0):
            r = r + slope * t
        return r, seg

    @classmethod
    def repeat(cls, s: Schedule, n: int) -> ScheduleBatch:
        """``n`` copies of one schedule."""

        def full(x):
            return np.full(n, float(x))

        return cls(
            np.tile(s.times, (n, 1)),
            np.tile(s.levels, (n, 1)),
            full(s.amplitude),
            full(s.frequency),
            full(s.phase),
            full(s.initial_yaw),
            full(s.slope),
        )

    def row(self, i: int) -> Schedule:
        """Row ``i`` as a :class:`Schedule`."""
        m = int(np.sum(np.isfinite(self.times[i])))
        slope = self.slope if self.slope is not None else np.zeros(len(self))
        return Schedule(
            self.times[i, :m].copy(),
            self.levels[i, :m].copy(),
            float(self.amplitude[i]),
            float(self.frequency[i]),
            float(self.phase[i]),
            float(self.initial_yaw[i]),
            float(slope[i]),
        )


def build_schedule(kind: Any, rng: np.random.Generator, duration: float) -> Schedule:
    """One episode's schedule of a schedule kind, checked to be a :class:`Schedule`."""
    s = kind.build(rng, duration)
    if not isinstance(s, Schedule):
        raise ValueError(
            f"{type(kind).__name__}.build(rng, duration) returned {type(s).__name__}; "
            "it must return a halfquad_gym.references.Schedule"
        )
    return s


def draw_schedules(kind: Any, episodes: Episodes, duration: float) -> ScheduleBatch:
    """One schedule of the schedule kind ``kind`` per episode of ``episodes``, each from its own stream.

    Uses the kind's own ``build_batch(rng, duration, n)`` where it has one (all
    built-in kinds do), with row-parallel draws (:class:`~halfquad_gym.streams.RowDraws`),
    and otherwise calls its ``build`` once per episode with that episode's generator.
    A single environment draws its episode's schedule the same way, as a batch of one.
    """
    n = len(episodes)
    if hasattr(kind, "build_batch"):
        b = kind.build_batch(episodes.draws("reference"), duration, n)
        if not isinstance(b, ScheduleBatch) or len(b) != n:
            raise ValueError(
                f"{type(kind).__name__}.build_batch(rng, duration, {n}) must return a ScheduleBatch of {n} rows, "
                f"got {type(b).__name__}"
            )
        return b
    return ScheduleBatch.of([build_schedule(kind, episodes.generator(i, "reference"), duration) for i in range(n)])


class ScheduleTracker:
    """Many schedules evaluated together, each at its own time, and each one's current level tracked
    (the vector environment).  Loaded from a :class:`ScheduleBatch`, the schedules' data.

    Besides the stateless :meth:`segment` and :meth:`value`, it tracks each row's
    current level (:meth:`restart`, :meth:`tick`, :attr:`level`), so that a step of
    the vector environment costs one comparison while no level changes.
    """

    def __init__(self, n: int, max_segments: int = 64) -> None:
        self.times = np.full((n, max_segments), np.inf)
        self.levels = np.zeros((n, max_segments))
        self.amplitude = np.zeros(n)
        self.frequency = np.zeros(n)
        self.phase = np.zeros(n)
        self.slope = np.zeros(n)
        self._rows = np.arange(n)
        self._sine = False
        self._ramp = False
        #: current level index and constant part of the reference of each row
        self.seg = np.zeros(n, dtype=np.int64)
        self.level = np.zeros(n)
        self._due = np.full(n, np.inf)  # start time of each row's next level, less the grid tolerance
        # flat views for 1-D gathers (a row's last column is always inf: seg + 1 stays in it)
        self._times_flat, self._levels_flat = self.times.reshape(-1), self.levels.reshape(-1)
        self._width = max_segments

    def set(self, i: int, s: Schedule) -> None:
        """Load schedule ``s`` into row ``i`` (then :meth:`restart` it)."""
        self.load(np.array([i]), ScheduleBatch.of([s]))

    def _fit(self, k: int) -> None:
        """Widen the tables so that schedules of ``k`` segments fit (with an inf column after them)."""
        if k < self._width:
            return
        width = max(k + 1, 2 * self._width)
        n = self.times.shape[0]
        times, levels = np.full((n, width), np.inf), np.empty((n, width))
        times[:, : self._width] = self.times
        levels[:, : self._width] = self.levels
        levels[:, self._width :] = self.levels[:, -1:]
        self.times, self.levels, self._width = times, levels, width
        self._times_flat, self._levels_flat = self.times.reshape(-1), self.levels.reshape(-1)

    def load(self, idx: np.ndarray, batch: ScheduleBatch) -> None:
        """Load ``batch`` (one schedule per index) into rows ``idx`` (then :meth:`restart` them)."""
        k = batch.times.shape[1]
        self._fit(k)
        self.times[idx] = np.inf
        self.times[idx, :k] = batch.times
        self.levels[idx] = batch.levels[:, -1:]
        self.levels[idx, :k] = batch.levels
        self.amplitude[idx], self.frequency[idx], self.phase[idx] = batch.amplitude, batch.frequency, batch.phase
        self.slope[idx] = batch.slope
        self._sine = bool(np.any(self.amplitude != 0.0))
        self._ramp = bool(np.any(self.slope != 0.0))

    def segment(self, t: np.ndarray, dt: float) -> np.ndarray:
        """Level index of each row at its time ``t`` (times on the ``dt`` grid)."""
        return (self.times <= (t + 1e-9 * dt)[:, None]).sum(axis=1) - 1

    def value(self, t: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Reference of each row at its time ``t`` and level ``seg``, rad."""
        return self._add_sine(self.levels[self._rows, seg], t)

    def _add_sine(self, r: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The levels plus each row's sine and ramp."""
        if self._sine:
            r = r + self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)
        if self._ramp:
            r = r + self.slope * t
        return r

    def _track(self, idx: np.ndarray, seg: np.ndarray, dt: float) -> None:
        self.seg[idx] = seg
        flat = idx * self._width + seg
        self.level[idx] = self._levels_flat.take(flat)
        self._due[idx] = self._times_flat.take(flat + 1) - 1e-9 * dt

    def restart(self, idx: np.ndarray, t: np.ndarray, dt: float) -> None:
        """Find the current level of rows ``idx`` at their times ``t`` (after :meth:`set`)."""
        self._track(idx, self.segment(t, dt)[idx], dt)

    @property
    def moving(self) -> bool:
        """Whether some row's reference moves between level changes (a sine or a ramp)."""
        return self._sine or self._ramp

    def tick(self, t: np.ndarray, dt: float) -> np.ndarray:
        """Move every row to time ``t``, one grid step on; levels last longer than ``dt``.

        Returns
        -------
        ndarray of bool
            The rows whose level changed.
        """
        changed = self._due <= t
        if changed.any():
            idx = changed.nonzero()[0]
            self._track(idx, self.seg[idx] + 1, dt)
        return changed

    def current(self, t: np.ndarray) -> np.ndarray:
        """Reference of each row at its time ``t`` (its tracked level plus any sine), rad."""
        return self._add_sine(self.level, t) if self.moving else self.level.copy()


def _num(default: float, lo: float | str = -math.inf, open_lo: bool = False) -> Any:
    """A reference field: a finite number of at least ``lo`` (a bound, or the name of
    another field), above it if ``open_lo``."""
    return field(default=default, metadata={"lo": lo, "open_lo": open_lo})


class _Checked:
    """Validates every field declared with :func:`_num` on construction."""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            value, lo, open_lo = getattr(self, f.name), f.metadata["lo"], f.metadata["open_lo"]
            name = f"{type(self).__name__}.{f.name}"
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            bound = getattr(self, lo) if isinstance(lo, str) else lo
            if value <= bound if open_lo else value < bound:
                text = f"{'(' if open_lo else '['}{bound}, inf)" + (f" (>= {lo})" if isinstance(lo, str) else "")
                raise ValueError(f"{name}={value!r} is out of range; allowed {text}")


@dataclass(frozen=True)
class Step(_Checked):
    """A single step from rest: ``initial`` before ``time``, ``final`` after (rad, s)."""

    final: float = _num(45 * DEG)
    initial: float = _num(0.0)
    time: float = _num(0.0, 0.0)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        if self.time > 0.0:
            return Schedule(np.array([0.0, self.time]), np.array([self.initial, self.final]), initial_yaw=self.initial)
        return Schedule(np.array([0.0]), np.array([self.final]), initial_yaw=self.initial)

    def build_batch(self, rng: np.random.Generator, duration: float, n: int) -> ScheduleBatch:
        return ScheduleBatch.repeat(self.build(rng, duration), n)


@dataclass(frozen=True)
class LabSquare(_Checked):
    """The lab guide's test: -amplitude for 0 <= t < half_period, +amplitude until 2 half_periods, ...

    The plant starts at rest at ``-amplitude``; the scored step is the one at
    ``t = half_period`` (10 s by default: -45 deg to +45 deg).
    """

    amplitude: float = _num(45 * DEG, 0.0, open_lo=True)
    half_period: float = _num(10.0, 0.0, open_lo=True)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        n = max(1, int(math.ceil(duration / self.half_period)) + 1)
        times = np.arange(n) * self.half_period
        levels = np.where(np.arange(n) % 2 == 0, -self.amplitude, self.amplitude)
        return Schedule(times, levels.astype(float), initial_yaw=-self.amplitude)

    def build_batch(self, rng: np.random.Generator, duration: float, n: int) -> ScheduleBatch:
        return ScheduleBatch.repeat(self.build(rng, duration), n)


@dataclass(frozen=True)
class RandomSteps(_Checked):
    """Random step sequence, the training default.

    Each new level is the previous one plus a step of random sign whose magnitude is
    uniform in ``[min_step, max_step]`` (rad), reflected into ``[-max_angle,
    max_angle]``; each level is held for a time uniform in ``[min_hold, max_hold]``
    (s).  The plant starts at rest at a yaw uniform in ``[-max_angle, max_angle]``.
    """

    min_step: float = _num(5 * DEG, 0.0)
    max_step: float = _num(180 * DEG, "min_step")
    max_angle: float = _num(180 * DEG, 0.0, open_lo=True)
    min_hold: float = _num(4.0, 0.0, open_lo=True)
    max_hold: float = _num(8.0, "min_hold")

    def _reflect(self, level):
        """Fold a level into ``[-max_angle, max_angle]`` (floats or arrays)."""
        span = 2.0 * self.max_angle
        y = (level + self.max_angle) % (2.0 * span)
        if isinstance(y, np.ndarray):
            return np.where(y > span, 2.0 * span - y, y) - self.max_angle
        return (2.0 * span - y if y > span else y) - self.max_angle

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        return self.build_batch(rng, duration, 1).row(0)

    def build_batch(self, rng: np.random.Generator, duration: float, n: int) -> ScheduleBatch:
        """:meth:`build`'s process for ``n`` episodes, drawn row-parallel (each row's draws first by row)."""
        yaw0 = rng.uniform(-self.max_angle, self.max_angle, n)
        k = int(math.ceil(duration / self.min_hold)) + 1  # holds last >= min_hold
        steps = rng.uniform(self.min_step, self.max_step, (n, k)) * np.where(rng.random((n, k)) < 0.5, -1.0, 1.0)
        holds = rng.uniform(self.min_hold, self.max_hold, (n, k - 1))
        times = np.zeros((n, k))
        np.cumsum(holds, axis=1, out=times[:, 1:])
        live = times < duration
        m = int(live.sum(axis=1).max())  # columns any row uses
        levels = np.empty((n, m))
        level = yaw0
        for j in range(m):
            level = self._reflect(level + steps[:, j])
            levels[:, j] = level
        live, times = live[:, :m], times[:, :m]
        last = live.sum(axis=1) - 1
        levels = np.where(live, levels, levels[np.arange(n), last][:, None])
        zeros = np.zeros(n)
        return ScheduleBatch(np.where(live, times, np.inf), levels, zeros, zeros.copy(), zeros.copy(), yaw0)


@dataclass(frozen=True)
class Sine(_Checked):
    """A sinusoidal setpoint ``offset + amplitude sin(2 pi frequency t)``, starting at rest at ``offset``."""

    amplitude: float = _num(45 * DEG)
    frequency: float = _num(0.1, 0.0)
    offset: float = _num(0.0)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        return Schedule(np.array([0.0]), np.array([self.offset]), self.amplitude, self.frequency, 0.0, self.offset)

    def build_batch(self, rng: np.random.Generator, duration: float, n: int) -> ScheduleBatch:
        return ScheduleBatch.repeat(self.build(rng, duration), n)


@dataclass(frozen=True)
class Ramp(_Checked):
    """A ramp ``offset + rate t`` (rad, rad/s), starting at rest at ``offset``: the yaw axis has no
    end stop, so any rate can be held for the whole episode."""

    rate: float = _num(20 * DEG)
    offset: float = _num(0.0)

    def build(self, rng: np.random.Generator, duration: float) -> Schedule:
        return Schedule(np.array([0.0]), np.array([self.offset]), initial_yaw=self.offset, slope=self.rate)

    def build_batch(self, rng: np.random.Generator, duration: float, n: int) -> ScheduleBatch:
        return ScheduleBatch.repeat(self.build(rng, duration), n)


#: the built-in schedule kinds
ScheduleKind = Step | LabSquare | RandomSteps | Sine | Ramp

#: The schedule names the environments accept (``schedule=``).
SCHEDULES: dict[str, type] = {
    "random_steps": RandomSteps,
    "step": Step,
    "sine": Sine,
    "lab_square": LabSquare,
    "ramp": Ramp,
}


def make_schedule(spec: str | ScheduleKind) -> ScheduleKind:
    """A schedule kind from a name in :data:`SCHEDULES` or an object with ``build``."""
    if isinstance(spec, str):
        if spec not in SCHEDULES:
            raise ValueError(f"unknown schedule {spec!r}; valid names: {sorted(SCHEDULES)}")
        return SCHEDULES[spec]()
    if not callable(getattr(spec, "build", None)):
        raise ValueError(
            f"schedule must be one of {sorted(SCHEDULES)} or an object with build(rng, duration), got {spec!r}"
        )
    return spec


#: the names of 0.4, for one release: the tracker's (the words of ScheduleBatch swapped), and the schedule
#: kinds' ("reference" named the setpoint signal and its schedule both)
__getattr__ = renamed_attributes(
    __name__,
    {
        "BatchSchedule": "ScheduleTracker",
        "Reference": "ScheduleKind",
        "REFERENCES": "SCHEDULES",
        "make_reference": "make_schedule",
    },
)
