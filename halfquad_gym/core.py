"""The task's step, written once: pure functions over an explicit state, on any backend.

This is the functional core of ``HalfQuadYaw-v1`` (the pattern of Gymnasium's
``FuncEnv`` and its ``phys2d`` environments).  What the task adds to the plant is
bookkeeping: the setpoint and its change, the previous action, the error integral
since the last setpoint change, the side the yaw approaches the setpoint from, and
how long ago and how far it has gone since (the reward's late-peak term).
It lives in a :class:`Track`, started by :func:`begin` and moved on by
:func:`advance`, which also pays the step's reward; :func:`observation` reads the
observation off it and the sensors.

:func:`period` is the whole control period on top of them: clip the action, hold
its voltage on the plant, read the sensors, count the saturation, move the track
on and observe.  :func:`start` is the period's reset.  Every environment is a thin
caller of the two, and only says how its plant takes a voltage and answers with a
:class:`Reading`.

Every function takes its backend (:mod:`halfquad_gym.backend`) and works on one
plant (floats), a batch (numpy arrays) or a traced batch (``jax.numpy``):

* the single environment (:class:`~halfquad_gym.env.HalfQuadYawEnv`, and the hardware
  environment built on it) on floats;
* the vector environment (:class:`~halfquad_gym.vector.HalfQuadYawVectorEnv`) on arrays;
* the JAX environment (:mod:`halfquad_gym.jax_env`), under ``jit`` and ``vmap``.

So a new stateful reward term, or a new observation entry, is a change here, in one place.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .backend import Backend
from .specs import SATURATION_FRACTION
from .task import ANGLE_BOUND, INTEGRAL_BOUND, LATE_AFTER, PRECISION_SCALE, RewardWeights, approach_side, reward

__all__ = ["Track", "Reading", "begin", "advance", "observation", "observe", "start", "period"]


class Track(NamedTuple):
    """The task's own state beside the plant's (floats, or one entry per plant).

    Attributes
    ----------
    reference : float or array
        The setpoint now, rad.
    reference_step : float or array
        Its change over the last period, bounded by :data:`~halfquad_gym.task.ANGLE_BOUND`
        (0 at reset, and between changes of a stepped reference).
    prev_action : float or array
        The last applied action, in [-1, 1].
    integral : float or array
        Integral of the measured error since the last setpoint change, rad s, clamped to
        :data:`~halfquad_gym.task.INTEGRAL_BOUND`.
    approach : float or array
        The side the yaw approaches the setpoint from (the reward's overshoot term):
        the sign of the error when the setpoint last changed.
    elapsed : float or array
        Time since the setpoint last changed (or since reset), s.
    peak : float or array
        The furthest the yaw has gone in the approach direction since then,
        ``max(approach * yaw)``, rad (the reward's late-peak term).
    """

    reference: Any
    reference_step: Any
    prev_action: Any
    integral: Any
    approach: Any
    elapsed: Any
    peak: Any


def begin(reference: Any, yaw: Any, xp: Backend) -> Track:
    """The track at reset: setpoint ``reference`` (rad), the yaw at ``yaw`` (rad), nothing done yet."""
    zero = xp.zeros_like(reference)
    approach = approach_side(reference - yaw, xp)
    return Track(reference, zero, zero, zero, approach, zero, approach * yaw)


def advance(
    track: Track,
    reference: Any,
    moved: Any,
    action: Any,
    encoder: Any,
    yaw: Any,
    saturated: Any,
    dt: float,
    weights: RewardWeights,
    xp: Backend,
) -> tuple[Track, Any]:
    """The track after one period, and the period's reward.

    Parameters
    ----------
    track : Track
        Before the period.
    reference : float or array
        The setpoint at the period's end, rad.
    moved : bool or array of bool
        Whether the setpoint moved to a new level at the period's end: the integral,
        the elapsed time and the peak restart there, and the approach side is taken anew.
    action : float or array
        The action applied over the period, in [-1, 1].
    encoder : float or array
        The encoder's yaw at the period's end, rad (what the integral sums).
    yaw : float or array
        The yaw the reward scores, rad: the true one where the plant knows it.
    saturated : float, bool or array
        Whether the applied voltage reached the saturation budget's level.
    dt : float
        Control period, s.
    weights : RewardWeights
        The reward's weights.
    xp : backend

    Returns
    -------
    track : Track
    reward : float or array
    """
    dr = xp.clip(reference - track.reference, -ANGLE_BOUND, ANGLE_BOUND)
    err = reference - yaw
    integral, approach, elapsed, peak = track.integral, track.approach, track.elapsed + dt, track.peak
    if xp.any(moved):  # a shortcut only: all are unchanged where nothing moved
        integral = xp.where(moved, 0.0, integral)
        approach = xp.where(moved, approach_side(err, xp), approach)
        elapsed = xp.where(moved, 0.0, elapsed)
        peak = xp.where(moved, approach * yaw, peak)
    integral = xp.clip(integral + (reference - encoder) * dt, -INTEGRAL_BOUND, INTEGRAL_BOUND)
    # a new peak in the approach direction (none where the setpoint just moved: the peak
    # restarted at the yaw), late once the peak-time spec has passed since the change, and
    # needless where the yaw had already come within the e_ss spec of the setpoint
    progress = approach * yaw
    late = (progress > peak) & (elapsed > LATE_AFTER + 1e-9) & (approach * reference - peak <= PRECISION_SCALE)
    peak = xp.maximum(peak, progress)
    rew = reward(err, action, saturated, xp, weights, approach, late)
    return Track(reference, dr, action, integral, approach, elapsed, peak), rew


def observation(track: Track, encoder: Any, gyro: Any, xp: Backend) -> tuple[Any, Any, Any, Any, Any]:
    """The observation's entries, in the order of :data:`~halfquad_gym.task.OBS_NAMES`.

    The gyro, the action and the integral are bounded at their source; the error is
    clipped to :data:`~halfquad_gym.task.ANGLE_BOUND`.
    """
    error = xp.clip(track.reference - encoder, -ANGLE_BOUND, ANGLE_BOUND)
    return error, gyro, track.reference_step, track.prev_action, track.integral


def observe(track: Track, encoder: Any, rate: Any, xp: Backend) -> Any:
    """The observation as the agent sees it: float32, its last axis in the order of
    :data:`~halfquad_gym.task.OBS_NAMES` (one vector, or one row per plant)."""
    return xp.observation_vector(observation(track, encoder, rate, xp))


class Reading(NamedTuple):
    """What a plant answers to one period's voltage (floats, or one entry per plant).

    Attributes
    ----------
    applied : float or array
        The voltage applied over the period after saturation, V.
    encoder : float or array
        The encoder's yaw at the period's end, rad.
    rate : float or array
        The yaw rate the sensors read (the gyro's, or the encoder's velocity), rad/s.
    yaw : float or array
        The yaw the reward scores, rad: the true one where the plant knows it, the
        encoder's otherwise.
    plant : Any
        The plant's state after the period, for a caller that carries it itself (the JAX
        environment); ``None`` where the plant keeps its own.
    """

    applied: Any
    encoder: Any
    rate: Any
    yaw: Any
    plant: Any = None


def start(reference: Any, encoder: Any, rate: Any, yaw: Any, xp: Backend) -> tuple[Track, Any]:
    """The track and the observation at reset: setpoint ``reference``, the plant at rest at ``yaw``
    with the sensors reading ``encoder`` and ``rate``."""
    track = begin(reference, yaw, xp)
    return track, observe(track, encoder, rate, xp)


def period(
    track: Track,
    reference: Any,
    moved: Any,
    action: Any,
    plant: Callable[[Any], Reading | tuple],
    voltage_limit: Any,
    dt: float,
    weights: RewardWeights,
    xp: Backend,
) -> tuple[Track, Any, Any, Any, Any, Any]:
    """One control period of the task, on any backend.

    Parameters
    ----------
    track : Track
        Before the period.
    reference, moved : float or array, bool or array of bool
        The setpoint at the period's end (rad) and whether it moved to a new level
        there (:func:`advance`).
    action : float or array
        The agent's action; clipped to [-1, 1] first (a finite one: the caller refuses
        the others, or sanitises them).
    plant : callable
        Holds a voltage (V) for one period and answers with a :class:`Reading` (or a
        plain tuple in its order: the single environment's fast path).
    voltage_limit : float or array
        The voltage that the action 1.0 means, V; the saturation counts from
        :data:`~halfquad_gym.specs.SATURATION_FRACTION` of it, as the metrics do.
    dt, weights, xp
        As :func:`advance`.

    Returns
    -------
    track : Track
        After the period.
    observation : float32 array
        At the period's end (:func:`observe`).
    reward : float or array
        The period's.
    action : float or array
        The action applied, clipped to [-1, 1].
    clipped : bool or array of bool
        Whether the action given was outside [-1, 1].
    reading : Reading or tuple
        What the plant answered.
    """
    a = xp.clip(action, -1.0, 1.0)
    reading = plant(a * voltage_limit)
    applied, encoder, rate, yaw = reading[0], reading[1], reading[2], reading[3]
    saturated = xp.abs(applied) >= SATURATION_FRACTION * voltage_limit
    track, rew = advance(track, reference, moved, a, encoder, yaw, saturated, dt, weights, xp)
    return track, observe(track, encoder, rate, xp), rew, a, action != a, reading
