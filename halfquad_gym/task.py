"""The yaw-tracking task: what the single env, the vector env and the baselines share.

* the observation layout (:data:`OBS_NAMES`, :data:`OBS`), its bounds and
  :func:`observation_space`;
* the per-step :func:`reward`, one formula for one plant or a batch;
* :class:`EnvConfig`, the validated, frozen settings of an environment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple, TypedDict, Unpack, cast

import numpy as np
from gymnasium import spaces

from .backend import Backend, backend_of
from .deprecation import renamed
from .disturbances import Disturbances, make_disturbances
from .params import AeroParams, Profile, get_profile, validate_dt
from .references import make_schedule
from .specs import LAB_SPECS

__all__ = [
    "OBS_NAMES",
    "OBS",
    "Columns",
    "columns",
    "ANGLE_BOUND",
    "INTEGRAL_BOUND",
    "REWARD_WEIGHTS",
    "RewardWeights",
    "TASK_WEIGHTS",
    "PRECISION_SCALE",
    "PRECISION_BAND",
    "LATE_AFTER",
    "observation_space",
    "setpoint_moved",
    "reward",
    "approach_side",
    "real_actions",
    "ACTION_FORMS",
    "EnvConfig",
    "EnvKwargs",
    "ENV_DEFAULTS",
    "ConfigView",
]

#: Names of the observation entries, in order.  No entry is an absolute angle, so the
#: task looks the same from every yaw (the axis has no end stop): ``reference_step`` is
#: the setpoint's change over the last period (0 but at a new setpoint), which is what an
#: observer needs to follow the setpoint in its own frame.  ``HalfQuadYaw-v0`` had the
#: absolute reference there.
OBS_NAMES = ("error", "gyro_rate", "reference_step", "prev_action", "error_integral")
#: Index of each observation entry by name.
OBS = {name: i for i, name in enumerate(OBS_NAMES)}


class Columns(NamedTuple):
    """The entries of a batch of observations by name (:func:`columns`), each an ``(n,)`` array."""

    error: np.ndarray
    gyro_rate: np.ndarray
    reference_step: np.ndarray
    prev_action: np.ndarray
    error_integral: np.ndarray


def columns(obs: Any) -> Columns:
    """A policy's view of observations (one, or an ``(n, 5)`` batch) by name, as float64 columns."""
    o = np.atleast_2d(np.asarray(obs, dtype=float))
    return Columns(*(o[:, i] for i in range(len(OBS_NAMES))))


#: Bounds of the observation entries that are not set by the sensors themselves.
ANGLE_BOUND = 4.0 * math.pi  # rad
INTEGRAL_BOUND = 0.5  # rad s
#: Weights of the reward terms (see :func:`reward`): ``HalfQuadYaw-v1``'s task.  ``hold``,
#: ``overshoot`` and ``late`` are 0 in the task; training may shape with them
#: (``reward_weights=``).
REWARD_WEIGHTS = {"effort": 0.05, "saturation": 0.1, "precision": 0.25, "hold": 0.0, "overshoot": 0.0, "late": 0.0}
#: After this long from a setpoint change, s, a new peak is a late one (the ``late`` term
#: of :func:`reward`): the lab's peak-time spec.
LATE_AFTER = LAB_SPECS.peak_time_s
PRECISION_SCALE = math.radians(2.0)  # rad; the lab's e_ss spec
#: Within this error the precision bonus is full: nothing is paid for the last fraction
#: of a degree, which the plant reaches only by creeping through its static friction.
PRECISION_BAND = math.radians(0.5)  # rad
#: gyro bound used where a plant's gyro has no finite range, rad/s
_UNBOUNDED_GYRO = 100.0


def observation_space(params: AeroParams) -> spaces.Box:
    """The observation space for plants with the sensors of ``params``.

    Entries 0 and 2 (angles) are bounded by :data:`ANGLE_BOUND`, entry 3 by 1 and entry
    4 by :data:`INTEGRAL_BOUND`.

    Parameters
    ----------
    params : AeroParams
        Supplies the gyro's range (entry 1's bound).

    Returns
    -------
    gymnasium.spaces.Box
        Shape ``(5,)``, float32, in the order of :data:`OBS_NAMES`.
    """
    g = float(params.gyro_range) if math.isfinite(params.gyro_range) else _UNBOUNDED_GYRO
    high = np.array([ANGLE_BOUND, g, ANGLE_BOUND, 1.0, INTEGRAL_BOUND], dtype=np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


def setpoint_moved(obs: np.ndarray) -> np.ndarray:
    """Rows of an ``(n, 5)`` batch of observations whose setpoint moved this period
    (a nonzero ``reference_step``): where a controller's integral restarts."""
    return np.abs(obs[:, OBS["reference_step"]]) > 1e-9


#: what an action may be, for error messages
ACTION_FORMS = "a real number or a real array (float or int, not bool, str or complex), e.g. np.array([0.5])"


def real_actions(action: Any) -> np.ndarray:
    """An action as a real numpy array, or ``ValueError`` naming the allowed forms.

    Parameters
    ----------
    action : float, int, sequence or ndarray
        Real numbers only: bools, strings, ``None``, dicts and complex numbers are refused.

    Returns
    -------
    numpy.ndarray
        The action's values (not yet checked for size, range or finiteness).
    """
    if isinstance(action, np.ndarray):
        a = action
    elif isinstance(action, (bool, np.bool_, str, bytes, dict)) or action is None:
        raise ValueError(f"action must be {ACTION_FORMS}; got {type(action).__name__} {action!r}")
    else:
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):
            raise ValueError(f"action must be {ACTION_FORMS}; got {type(action).__name__} {action!r}") from None
    if a.dtype.kind not in "fiu":
        raise ValueError(f"action must be {ACTION_FORMS}; got an array of dtype {a.dtype}")
    return a


def reward(
    error: Any,
    action: Any,
    saturated: Any,
    xp: Backend | None = None,
    weights: RewardWeights | None = None,
    approach: Any = 0.0,
    late: Any = 0.0,
) -> Any:
    """Per-step reward; floats or arrays.

    ``-min(|e|, pi)/pi - 0.05 |a| - 0.1 [saturated] + 0.25 exp(-(max(|e| - 0.5 deg, 0) / 2 deg)^2)``

    The effort term is linear, so holding the few volts that creep the yaw through its
    static friction costs as much as a degree of error earns, and the precision bonus is
    flat within half a degree: a policy gains nothing by creeping on after it stops,
    which would move its peak to the end of the record (``HalfQuadYaw-v0`` paid for it).

    Parameters
    ----------
    error : float or ndarray
        Tracking error ``r - psi``, rad: the true yaw where the plant knows it, the
        measured yaw otherwise (on hardware).
    action : float or ndarray
        Normalised action in [-1, 1].
    saturated : float, bool or ndarray
        1 when the applied voltage is at 99 % of the limit or beyond (as the metrics
        count it).
    xp : backend, optional
        Found from ``error`` if omitted.
    weights : RewardWeights, optional
        The terms' weights; the task's (:data:`REWARD_WEIGHTS`) if omitted.  A ``hold``
        weight adds ``- hold |a| exp(...)``: effort paid again where the precision bonus
        is paid, so that a policy that has arrived lets go of the voltage.  An
        ``overshoot`` weight adds ``- overshoot min(past / 2 deg, 1)``, where ``past``
        is how far the yaw is beyond the setpoint on the far side from ``approach``:
        the lab's PO spec counts that side only, and the task's terms are symmetric.
        A ``late`` weight adds ``- late`` in each period that sets a late peak.
    approach : float or ndarray
        The side the yaw approaches the setpoint from: the sign of the error when the
        setpoint last changed (:func:`approach_side`); 0 pays no overshoot.
    late : float, bool or ndarray
        1 where the period set a needless late peak: the yaw went further in the approach
        direction than ever since the setpoint changed, more than :data:`LATE_AFTER`
        after the change, when it had already come within the e_ss spec (2 deg) of the
        setpoint (:func:`~halfquad_gym.core.advance` keeps that account).  The lab's peak
        time is the time of the response's furthest point, so each such period moves it
        past the spec, where stopping would have passed: a policy that creeps on after
        it has stopped close enough pays for it.  Short of the band the yaw may go on
        (it fails the e_ss spec if it stops).

    Returns
    -------
    float or ndarray
        In ``[-1.15, 0.25]`` with the task's weights.
    """
    xp = xp or backend_of(error)
    ae = xp.minimum(xp.abs(error), math.pi)
    x = xp.maximum(ae - PRECISION_BAND, 0.0) / PRECISION_SCALE
    # exp(-x^2) < 1e-26 beyond x^2 = 60, where it no longer changes the sum (the first
    # term is then below -0.08); the cut keeps exp off arguments that underflow
    bonus = xp.exp(-xp.minimum(x * x, 60.0))
    w = weights or TASK_WEIGHTS
    effort = xp.abs(action)
    # ae / -pi is -(ae / pi) to the bit, one pass fewer on a batch
    r = ae / -math.pi - w.effort * effort - w.saturation * saturated + w.precision * bonus
    if w.hold:
        r = r - w.hold * effort * bonus
    if w.overshoot:
        past = xp.maximum(-(approach * error), 0.0)
        r = r - w.overshoot * xp.minimum(past / PRECISION_SCALE, 1.0)
    if w.late:
        r = r - w.late * late
    return r


def approach_side(error: Any, xp: Backend | None = None) -> Any:
    """The side a new setpoint is approached from (1, -1, or 0 on it): the sign of the
    error ``r - psi`` when the setpoint changes, which the ``overshoot`` term of
    :func:`reward` pays against until the next change."""
    xp = xp or backend_of(error)
    return xp.sign(error)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the terms of :func:`reward`; the defaults are the task's (:data:`REWARD_WEIGHTS`).

    Attributes
    ----------
    effort : float
        Per unit of ``|a|`` (the voltage as a fraction of the limit).
    saturation : float
        Per step at the voltage limit.
    precision : float
        Of the precision bonus (full within 0.5 deg, falling off over 2 deg).
    hold : float
        Effort paid again inside the precision bonus, ``hold |a| bonus``: a shaping term
        for training, 0 in the task.
    overshoot : float
        Per step beyond the setpoint on the far side from the approach, full from 2 deg
        past it: a shaping term for training, 0 in the task.
    late : float
        Per step that sets a new peak in the approach direction more than
        :data:`LATE_AFTER` (the peak-time spec) after the setpoint changed, once the yaw
        has come within 2 deg (the e_ss spec) of it: a shaping term for training, 0 in
        the task.
    """

    effort: float = REWARD_WEIGHTS["effort"]
    saturation: float = REWARD_WEIGHTS["saturation"]
    precision: float = REWARD_WEIGHTS["precision"]
    hold: float = REWARD_WEIGHTS["hold"]
    overshoot: float = REWARD_WEIGHTS["overshoot"]
    late: float = REWARD_WEIGHTS["late"]

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 <= v < math.inf):
                raise ValueError(f"reward weight {k!r} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, k, float(v))

    @classmethod
    def make(cls, spec: Any) -> RewardWeights:
        """From None (the task's), a :class:`RewardWeights`, or a dict of some of its fields."""
        if spec is None:
            return TASK_WEIGHTS
        if isinstance(spec, cls):
            return spec
        if not isinstance(spec, dict):
            raise ValueError(
                f"reward_weights must be None, a RewardWeights or a dict of {sorted(REWARD_WEIGHTS)}, "
                f"got {type(spec).__name__}"
            )
        unknown = sorted(set(spec) - set(REWARD_WEIGHTS))
        if unknown:
            raise ValueError(f"unknown reward weight(s) {unknown}; allowed: {sorted(REWARD_WEIGHTS)}")
        return cls(**spec)

    def changed(self) -> dict[str, float]:
        """The weights that differ from the task's (the dict form that configs keep)."""
        return {k: v for k, v in asdict(self).items() if v != REWARD_WEIGHTS[k]}


#: The task's weights.
TASK_WEIGHTS = RewardWeights()


class EnvKwargs(TypedDict, total=False):
    """The keyword arguments of ``HalfQuadYaw-v1`` that the single and the vector
    environment share (see :class:`~halfquad_gym.env.HalfQuadYawEnv`); defaults in
    :data:`ENV_DEFAULTS`."""

    profile: str | Profile
    params: AeroParams | None
    dt: float
    schedule: Any
    #: ``schedule``'s name in 0.4, for one release
    reference: Any
    episode_seconds: float
    render_mode: str | None
    disturbance: Any
    reward_weights: Any


def renamed_schedule(given: dict[str, Any], old: str, new: str) -> dict[str, Any]:
    """``given`` (an env's keyword arguments or a reset's options) with ``reference``, the name of ``schedule``
    in 0.4, under its new name, with a ``DeprecationWarning`` that says ``old`` and ``new``.  Giving both fails."""
    if "reference" not in given:
        return given
    if "schedule" in given:
        raise ValueError("schedule and reference (its name in 0.4) were both given; give schedule alone")
    out = {k: v for k, v in given.items() if k != "reference"}
    out["schedule"] = renamed(old, new, given["reference"], stacklevel=4)
    return out


#: The default of each of :class:`EnvKwargs` (``reference``, ``schedule``'s old name, has none).
ENV_DEFAULTS: EnvKwargs = {
    "profile": "lab",
    "params": None,
    "dt": 0.02,
    "schedule": "random_steps",
    "episode_seconds": 20.0,
    "render_mode": None,
    "disturbance": None,
    "reward_weights": None,
}


@dataclass(frozen=True)
class EnvConfig:
    """The validated settings of an environment (single or vector); build with :meth:`make`.

    Attributes
    ----------
    profile : Profile
        Plant profile, with ``params`` already applied as its nominal values.
    dt : float
        Control period, s.
    schedule : object
        The schedule kind that draws each episode's reference, with ``build(rng, duration)``
        (see :mod:`halfquad_gym.references`).
    episode_seconds : float
        Episode length, s.
    render_mode : str or None
    disturbance : tuple or None
        Disturbances of every episode (:mod:`halfquad_gym.disturbances`), or None.
    reward_weights : RewardWeights
        The reward's weights (the task's unless shaped for training).
    """

    profile: Profile
    dt: float
    schedule: Any
    episode_seconds: float
    render_mode: str | None = None
    disturbance: Disturbances | None = None
    reward_weights: RewardWeights = TASK_WEIGHTS

    @classmethod
    def make(cls, render_modes: Sequence[str] = ("human", "rgb_array"), **kwargs: Unpack[EnvKwargs]) -> EnvConfig:
        """Validate the keyword arguments of ``HalfQuadYaw-v1``; errors name the argument and what is allowed.

        Parameters
        ----------
        render_modes : sequence of str
            The modes the environment supports.
        **kwargs
            :class:`EnvKwargs`: ``profile`` (``"lab"``, ``"ideal"``, ``"randomized"``, a
            :class:`Profile` or a ``*.json`` profile file), ``params`` (an :class:`AeroParams` replacing the profile's
            nominal values), ``dt`` (s), ``schedule`` (a name of :data:`~halfquad_gym.references.SCHEDULES`
            or a schedule object; ``reference``, its name in 0.4, for one release),
            ``episode_seconds`` (positive, s), ``render_mode``, ``disturbance`` (see
            :func:`~halfquad_gym.disturbances.make_disturbances`) and ``reward_weights``
            (a dict of some of :data:`REWARD_WEIGHTS`, for shaping in training; see
            :class:`RewardWeights`).  Omitted ones take
            :data:`ENV_DEFAULTS`.

        Returns
        -------
        EnvConfig
        """
        unknown = sorted(set(kwargs) - set(ENV_DEFAULTS) - {"reference"})
        if unknown:
            raise TypeError(f"unknown keyword argument(s) {unknown}; allowed: {sorted(ENV_DEFAULTS)}")
        given = renamed_schedule(dict(kwargs), "HalfQuadYaw-v1(reference=)", "schedule=")
        args = cast(EnvKwargs, {**ENV_DEFAULTS, **given})
        prof = get_profile(args["profile"])
        params = args["params"]
        if params is not None:
            if not isinstance(params, AeroParams):
                raise ValueError(f"params must be an AeroParams, got {type(params).__name__}")
            prof = prof.with_nominal(params)
        render_mode = args["render_mode"]
        if render_mode is not None and render_mode not in render_modes:
            raise ValueError(f"render_mode={render_mode!r}; allowed: {list(render_modes)} or None")
        seconds = args["episode_seconds"]
        if isinstance(seconds, bool) or not (isinstance(seconds, (int, float)) and 0 < seconds < math.inf):
            raise ValueError(f"episode_seconds must be a positive number of seconds, got {seconds!r}")
        dt = validate_dt(args["dt"])
        if round(seconds / dt) < 1:
            raise ValueError(f"episode_seconds={seconds!r} s is shorter than one control period (dt={dt!r} s)")
        disturbance = make_disturbances(args["disturbance"])
        weights = RewardWeights.make(args["reward_weights"])
        return cls(prof, dt, make_schedule(args["schedule"]), float(seconds), render_mode, disturbance, weights)

    @property
    def reference(self) -> Any:
        """:attr:`schedule`'s name in 0.4, for one release."""
        return renamed("EnvConfig.reference", "EnvConfig.schedule", self.schedule)

    @property
    def n_steps(self) -> int:
        """Steps per episode, ``round(episode_seconds / dt)``."""
        return int(round(self.episode_seconds / self.dt))


class ConfigView:
    """The settings of an environment, read from its :class:`EnvConfig` (``self.config``)."""

    config: EnvConfig

    @property
    def profile(self) -> str:
        """Name of the plant profile: the simulated plant's, or on hardware the nominal model's."""
        return self.config.profile.name

    @property
    def runs_on(self) -> str:
        """Where the episodes run: ``"simulation"`` (the hardware env: ``"hardware"`` or ``"simulated-card"``)."""
        return "simulation"

    @property
    def scored_on(self) -> str:
        """What a scorecard of this env names as its profile: :attr:`profile` in simulation, else :attr:`runs_on`."""
        return self.profile if self.runs_on == "simulation" else self.runs_on

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.config.dt

    @property
    def reference(self) -> Any:
        """``config.schedule``, the schedule kind of each episode, under its name in 0.4, for one release."""
        return renamed("env.reference", "env.config.schedule", self.config.schedule)

    @property
    def episode_seconds(self) -> float:
        """Episode length, s."""
        return self.config.episode_seconds
