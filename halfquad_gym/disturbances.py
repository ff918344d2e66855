"""Disturbances: what a yaw controller on a real vehicle also meets, seeded and with units.

Six kinds, after safe-control-gym's (torques on the dynamics, faults in the sensors):

* ``torque_step``: a constant torque, N m, from ``start`` for ``duration`` s (a gust, a
  cable pulling); acts in :func:`dynamics.step <halfquad_gym.dynamics.step>`.
* ``torque_impulse``: an angular impulse, N m s, at ``time``: the rate jumps by
  ``impulse / Jy`` (a knock); acts in :func:`dynamics.kick <halfquad_gym.dynamics.kick>`.
* ``random_torque``: band-limited random torque, white noise through a first-order
  low-pass of ``bandwidth`` Hz with stationary std ``std`` N m; acts in
  :func:`dynamics.step <halfquad_gym.dynamics.step>`.
* ``gyro_bias_step``: the gyro's bias jumps by ``bias`` rad/s at ``start`` (a temperature
  shift); acts in :func:`sensors.gyro <halfquad_gym.sensors.gyro>`.
* ``encoder_glitch``: each sample, with ``probability``, the encoder reading is off by
  ``size`` rad (either sign) for that sample (a corrupted read); acts in
  :func:`sensors.encoder <halfquad_gym.sensors.encoder>`.
* ``encoder_drop``: each sample, with ``probability``, the encoder reading is the previous
  one (a dropped sample); acts in the plant's reading.

Positive torques turn the yaw positive (the yaw's own sign), whatever the sign of Kyp.

Any numeric field may be a ``(lo, hi)`` pair instead of a number: each episode then
draws it uniformly in that range (domain randomisation), and :class:`OneOf` draws one of
several disturbances per episode.  Times are seconds from the episode's start, on the
control grid: an event at time ``t`` acts from the first sample at or after ``t``.  Each
episode's disturbance is drawn from its own stream (:mod:`halfquad_gym.streams`), so
setting one changes nothing else the episode draws.

Pass them as ``gym.make("HalfQuadYaw-v1", disturbance=TorqueStep(0.03, start=5.0))``,
a list of them, or in their dict form ``{"kind": "torque_step", "torque": 0.03}``
(:func:`make_disturbances`); ``reset(options={"disturbance": ...})`` replaces the
default for one episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numpy as np

__all__ = [
    "TorqueStep",
    "TorqueImpulse",
    "RandomTorque",
    "GyroBiasStep",
    "EncoderGlitch",
    "EncoderDrop",
    "OneOf",
    "Disturbance",
    "Disturbances",
    "DISTURBANCE_KINDS",
    "make_disturbances",
    "DisturbanceTrace",
    "realize",
    "describe",
]

Number = float | tuple[float, float]


def _check(owner: str, name: str, value: Any, lo: float, hi: float, unit: str, open_lo: bool = False) -> None:
    """``value`` (a number or a ``(lo, hi)`` range) within ``[lo, hi]``, else ``ValueError`` naming both."""
    lb = "(" if open_lo else "["
    allowed = f"a number in {lb}{lo:g}, {hi:g}] {unit}, or a (low, high) range of them"

    def bad(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            return True
        v = float(v)
        if math.isnan(v) or (v <= lo if open_lo else v < lo) or v > hi:
            return True
        return math.isinf(v) and not math.isinf(hi)

    if isinstance(value, (tuple, list)):
        if len(value) != 2 or bad(value[0]) or bad(value[1]) or value[0] > value[1]:
            raise ValueError(f"{owner}.{name} must be {allowed} (low <= high); got {value!r}")
    elif bad(value):
        raise ValueError(f"{owner}.{name} must be {allowed}; got {type(value).__name__} {value!r}")


def _draw(value: Number, rng: np.random.Generator) -> float:
    """A number as given, or a uniform draw from a ``(lo, hi)`` range."""
    if isinstance(value, (tuple, list)):
        return float(rng.uniform(value[0], value[1]))
    return float(value)


class _Kind:
    """What every disturbance kind shares: its name, validation, dict form and its one place in
    :func:`realize` (:meth:`add_to`).  Defining a subclass registers it in :data:`DISTURBANCE_KINDS`."""

    kind: ClassVar[str]
    #: field -> (low, high, unit, low bound open)
    _bounds: ClassVar[dict[str, tuple[float, float, str, bool]]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        DISTURBANCE_KINDS[cls.kind] = cls

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        """Add this episode's draw of the disturbance to ``tr`` (samples at times ``t``)."""
        raise NotImplementedError  # pragma: no cover - every kind defines it

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]  # every kind is a dataclass
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(value))
            lo, hi, unit, open_lo = self._bounds[f.name]
            _check(type(self).__name__, f.name, value, lo, hi, unit, open_lo)

    def to_dict(self) -> dict[str, Any]:
        """The dict form, which :func:`make_disturbances` reads back."""
        d: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, tuple) else v
        return d


#: kind name -> class, for the dict form (filled as the kinds below are defined)
DISTURBANCE_KINDS: dict[str, type] = {}

_TIME = (0.0, math.inf, "s", False)
_DURATION = (0.0, math.inf, "s", True)
_PROBABILITY = (0.0, 1.0, "(a probability per sample)", False)


@dataclass(frozen=True)
class TorqueStep(_Kind):
    """A constant torque ``torque`` (N m) from ``start`` (s) for ``duration`` (s; ``inf``: to the end).

    For scale: the motors give ``2 |Kyp| 24 V = 0.13 N m`` at the voltage limit, and the
    ``lab`` plant's Coulomb friction is 0.011 N m.
    """

    torque: Number
    start: Number = 0.0
    duration: Number = math.inf
    kind: ClassVar[str] = "torque_step"
    _bounds: ClassVar = {"torque": (-10.0, 10.0, "N m", False), "start": _TIME, "duration": _DURATION}

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        tr.torque[_window(self.start, self.duration, rng, t)] += _draw(self.torque, rng)


@dataclass(frozen=True)
class TorqueImpulse(_Kind):
    """An angular impulse ``impulse`` (N m s) at ``time`` (s): the rate jumps by ``impulse / Jy``.

    The knock lands at the first control instant at or after ``time`` (``ceil(time / dt)``
    periods in), before that period's step; one due at or after the episode's last instant
    is not applied.
    """

    impulse: Number
    time: Number = 0.0
    kind: ClassVar[str] = "torque_impulse"
    _bounds: ClassVar = {"impulse": (-10.0, 10.0, "N m s", False), "time": _TIME}

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        k = int(math.ceil(_draw(self.time, rng) / dt - 1e-9))
        if k < t.size - 1:
            tr.impulse[k] += _draw(self.impulse, rng)


@dataclass(frozen=True)
class RandomTorque(_Kind):
    """Band-limited random torque: stationary std ``std`` (N m), a first-order spectrum of
    corner ``bandwidth`` (Hz), from ``start`` for ``duration`` s.

    Sampled exactly at the control period (an Ornstein-Uhlenbeck process,
    ``x[k+1] = c x[k] + std sqrt(1 - c^2) n[k]`` with ``c = exp(-2 pi bandwidth dt)``) and
    held over each period; it starts from its stationary law.
    """

    std: Number
    bandwidth: Number = 1.0
    start: Number = 0.0
    duration: Number = math.inf
    kind: ClassVar[str] = "random_torque"
    _bounds: ClassVar = {
        "std": (0.0, 10.0, "N m", False),
        "bandwidth": (0.0, 1e6, "Hz", True),
        "start": _TIME,
        "duration": _DURATION,
    }

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        on = _window(self.start, self.duration, rng, t)
        std, c = _draw(self.std, rng), math.exp(-2.0 * math.pi * _draw(self.bandwidth, rng) * dt)
        noise = rng.standard_normal(t.size)
        x = np.empty(t.size)
        x[0] = std * noise[0]
        # x[k+1] = c x[k] + std sqrt(1 - c^2) n[k+1], as a first-order recursive filter
        gain = std * math.sqrt(-math.expm1(2.0 * math.log(c))) if c > 0.0 else std
        import scipy.signal  # here: the core import stays free of scipy

        x[1:] = scipy.signal.lfilter([gain], [1.0, -c], noise[1:], zi=[c * x[0]])[0]
        tr.torque[on] += x[on]


@dataclass(frozen=True)
class GyroBiasStep(_Kind):
    """The gyro's bias jumps by ``bias`` (rad/s) at ``start`` (s) and stays."""

    bias: Number
    start: Number = 0.0
    kind: ClassVar[str] = "gyro_bias_step"
    _bounds: ClassVar = {"bias": (-10.0, 10.0, "rad/s", False), "start": _TIME}

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        tr.gyro_bias[_window(self.start, math.inf, rng, t)] += _draw(self.bias, rng)


@dataclass(frozen=True)
class EncoderGlitch(_Kind):
    """Each sample from ``start`` for ``duration`` s, with ``probability``, the encoder reads
    ``size`` rad off (sign at random) for that one sample."""

    probability: Number
    size: Number = math.radians(5.0)
    start: Number = 0.0
    duration: Number = math.inf
    kind: ClassVar[str] = "encoder_glitch"
    _bounds: ClassVar = {
        "probability": _PROBABILITY,
        "size": (0.0, 4 * math.pi, "rad", False),
        "start": _TIME,
        "duration": _DURATION,
    }

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        on = _window(self.start, self.duration, rng, t)
        p, size = _draw(self.probability, rng), _draw(self.size, rng)
        hit = on & (rng.random(t.size) < p)
        tr.encoder_offset[hit] += size * rng.choice((-1.0, 1.0), size=int(hit.sum()))


@dataclass(frozen=True)
class EncoderDrop(_Kind):
    """Each sample from ``start`` for ``duration`` s, with ``probability``, the encoder reading
    is not refreshed: it repeats the previous one."""

    probability: Number
    start: Number = 0.0
    duration: Number = math.inf
    kind: ClassVar[str] = "encoder_drop"
    _bounds: ClassVar = {"probability": _PROBABILITY, "start": _TIME, "duration": _DURATION}

    def add_to(self, tr: DisturbanceTrace, t: np.ndarray, dt: float, rng: np.random.Generator) -> None:
        on = _window(self.start, self.duration, rng, t)
        tr.encoder_drop[on & (rng.random(t.size) < _draw(self.probability, rng))] = True


Disturbance = TorqueStep | TorqueImpulse | RandomTorque | GyroBiasStep | EncoderGlitch | EncoderDrop


@dataclass(frozen=True)
class OneOf:
    """One of ``choices`` per episode, drawn with ``weights`` (equal by default); ``None`` is
    a choice too (an episode without that disturbance)."""

    choices: tuple[Any, ...]
    weights: tuple[float, ...] | None = None
    kind: ClassVar[str] = "one_of"

    def __post_init__(self) -> None:
        choices = tuple(None if c is None else _one(c) for c in self.choices)
        if not choices:
            raise ValueError("OneOf.choices must hold at least one disturbance (or None)")
        object.__setattr__(self, "choices", choices)
        if self.weights is not None:
            w = tuple(float(x) for x in self.weights)
            if len(w) != len(choices) or not all(math.isfinite(x) and x >= 0 for x in w) or sum(w) <= 0:
                raise ValueError(
                    f"OneOf.weights must be {len(choices)} nonnegative finite numbers, not all 0; got {self.weights!r}"
                )
            object.__setattr__(self, "weights", w)

    def to_dict(self) -> dict[str, Any]:
        """The dict form."""
        d: dict[str, Any] = {"kind": self.kind, "choices": [None if c is None else c.to_dict() for c in self.choices]}
        if self.weights is not None:
            d["weights"] = list(self.weights)
        return d


#: what ``disturbance=`` takes: a tuple of these (see :func:`make_disturbances`)
Disturbances = tuple[Disturbance | OneOf, ...]
_FORMS = (
    f"None, a disturbance ({', '.join(c.__name__ for c in DISTURBANCE_KINDS.values())}, OneOf), its dict form "
    f"{{'kind': ...}} with kind one of {sorted([*DISTURBANCE_KINDS, 'one_of'])}, or a list of them"
)


def _one(spec: Any) -> Disturbance | OneOf:
    if isinstance(spec, (_Kind, OneOf)):
        return spec  # type: ignore[return-value]  # every _Kind is one of Disturbance
    if isinstance(spec, dict):
        d = dict(spec)
        kind = d.pop("kind", None)
        if kind == "one_of":
            return OneOf(tuple(d.pop("choices", ())), d.pop("weights", None), **d)
        if kind not in DISTURBANCE_KINDS:
            raise ValueError(
                f"a disturbance's 'kind' must be one of {sorted(DISTURBANCE_KINDS)} or 'one_of'; got {kind!r}"
            )
        cls = DISTURBANCE_KINDS[kind]
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown field(s) {unknown} of a {kind!r} disturbance; allowed: {sorted(names)}")
        try:
            return cls(**d)
        except TypeError as exc:  # a required field missing
            raise ValueError(f"a {kind!r} disturbance needs the fields {sorted(names)}: {exc}") from None
    raise ValueError(f"disturbance must be {_FORMS}; got {type(spec).__name__} {spec!r}")


def make_disturbances(spec: Any) -> Disturbances | None:
    """``disturbance=`` as a validated tuple, or ``None`` for none.

    Parameters
    ----------
    spec : None, disturbance, dict, or a list or tuple of them

    Returns
    -------
    tuple or None
        ``None`` for ``None`` or an empty list.

    Raises
    ------
    ValueError
        Naming what was wrong and the allowed forms.
    """
    if spec is None:
        return None
    items = list(spec) if isinstance(spec, (list, tuple)) else [spec]
    out = tuple(_one(s) for s in items)
    return out or None


class DisturbanceTrace(NamedTuple):
    """One episode's disturbances, sample by sample: arrays of ``steps + 1`` entries.

    ``torque[k]`` (N m) is held over period ``k`` (from ``t_k`` to ``t_k+1``);
    ``impulse[k]`` (N m s) acts at ``t_k``, before that period; ``gyro_bias[k]``
    (rad/s), ``encoder_offset[k]`` (rad) and ``encoder_drop[k]`` act on the reading at
    ``t_k``.
    """

    torque: np.ndarray
    impulse: np.ndarray
    gyro_bias: np.ndarray
    encoder_offset: np.ndarray
    encoder_drop: np.ndarray

    @classmethod
    def zeros(cls, steps: int) -> DisturbanceTrace:
        z = np.zeros(steps + 1)
        return cls(z, z.copy(), z.copy(), z.copy(), np.zeros(steps + 1, dtype=bool))

    def at(self, k: Any, rows: Any = None, xp: Any = None) -> DisturbanceTrace:
        """The entries at sample ``k``, or at the trace's last sample past its end.

        A trace of one episode (1-D arrays, ``rows=None``) at an int ``k`` gives floats;
        a trace of many (one row per episode: the vector environment's plants, the JAX
        environment's bank) gives rows ``rows`` at each one's own sample ``k``, on the
        array backend ``xp`` (:mod:`~halfquad_gym.backend`).
        """
        if rows is None:
            return DisturbanceTrace(*(x[min(k, x.size - 1)].item() for x in self))
        return DisturbanceTrace(*(x[rows, xp.minimum(k, x.shape[1] - 1)] for x in self))

    def faults(self, held: Any = None) -> dict[str, Any]:
        """The sensor faults of entries at one sample (:meth:`at`), as
        :func:`~halfquad_gym.sensors.read` takes them.  The encoder's drop holds its last
        reading ``held``; ``None`` is a reset's reading, which no drop holds."""
        faults = {"offset": self.encoder_offset, "bias_step": self.gyro_bias}
        if held is not None:
            faults.update(drop=self.encoder_drop, held=held)
        return faults


def _window(start: Number, duration: Number, rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    t0 = _draw(start, rng)
    t1 = t0 + _draw(duration, rng)
    return (t >= t0 - 1e-9) & (t < t1 - 1e-9)


def realize(disturbances: Disturbances | None, rng: np.random.Generator, dt: float, steps: int) -> DisturbanceTrace:
    """One episode's :class:`DisturbanceTrace` of ``disturbances`` (added up), drawn from ``rng``.

    Parameters
    ----------
    disturbances : tuple or None
        From :func:`make_disturbances`.
    rng : numpy.random.Generator
        Source of the ranges' draws and the random processes.
    dt : float
        Control period, s.
    steps : int
        Periods in the episode.
    """
    tr = DisturbanceTrace.zeros(steps)
    t = np.arange(steps + 1) * dt
    todo = list(disturbances or ())
    while todo:
        d = todo.pop(0)
        if isinstance(d, OneOf):
            w = None if d.weights is None else np.asarray(d.weights) / sum(d.weights)
            pick = d.choices[int(rng.choice(len(d.choices), p=w))]
            if pick is not None:
                todo.insert(0, pick)
        elif isinstance(d, _Kind):
            d.add_to(tr, t, dt, rng)
        else:  # pragma: no cover - make_disturbances admits only the kinds above
            raise TypeError(f"not a disturbance: {d!r}")
    tr.encoder_drop[0] = False  # the first reading of an episode is always fresh
    return tr


def describe(disturbances: Sequence[Any] | None) -> str:
    """A short text of ``disturbances`` for logs and tables."""
    if not disturbances:
        return "none"
    return "; ".join(f"{d.to_dict()}" for d in disturbances)
