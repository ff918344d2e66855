"""``HalfQuadYaw-v1``: yaw tracking on the Quanser Aero half-quadrotor."""

from __future__ import annotations

import math
from typing import Any, Unpack

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import core
from .backend import Floats
from .disturbances import make_disturbances
from .params import AeroParams
from .plant import Plant, simulator
from .references import Schedule, draw_schedules, make_schedule
from .streams import EpisodeSeeds
from .task import ConfigView, EnvConfig, EnvKwargs, observation_space, real_actions, renamed_schedule

__all__ = ["HalfQuadYawEnv"]


class HalfQuadYawEnv(ConfigView, gym.Env):
    r"""Yaw tracking on the Quanser Aero in its half-quadrotor configuration.

    ## Description

    The Aero's pitch axis is locked and both rotors face down, so one voltage ``u``
    on both motors turns the yaw ``psi`` (lab guide, section 2):

        Jy psi'' + Dy psi' = -2 Kyp u

    with ``Jy = 0.0219921 kg m^2``, ``Dy = 0.0220 N m s/rad`` and ``Kyp = -0.0027 N m/V``.
    The agent must make the yaw follow a setpoint and meet the lab's specifications:
    steady-state error <= 2 deg, peak time <= 2 s, overshoot <= 7.5 %, |u| <= 24 V
    with saturation only for a short instant.

    The plant is simulated exactly (:mod:`halfquad_gym.dynamics`): zero-order hold
    over each control period, the linear part in closed form, and Coulomb/static
    friction with its stick/slip events located exactly.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the motor voltage as a fraction of the voltage
    limit (24 V).  A finite action outside the box is clipped, as the amplifier
    would, and ``info["action_clipped"]`` says so.  A non-finite action raises
    ``ValueError`` and leaves the state unchanged.

    | Num | Action  | Min | Max | Unit                |
    |-----|---------|-----|-----|---------------------|
    | 0   | voltage | -1  | 1   | fraction of 24 V    |

    ## Observation Space

    ``Box(5,)``, float32: only what the hardware measures, plus the agent's own memory.

    | Num | Observation      | Min     | Max    | Unit  | Source                              |
    |-----|------------------|---------|--------|-------|-------------------------------------|
    | 0   | error            | -4 pi   | 4 pi   | rad   | reference - encoder yaw             |
    | 1   | gyro_rate        | -8.73   | 8.73   | rad/s | IMU gyro (bias, noise, +/-500 deg/s)|
    | 2   | reference_step   | -4 pi   | 4 pi   | rad   | setpoint change over the last period|
    |     |                  |         |        |       | (0 at reset and between changes)    |
    | 3   | prev_action      | -1      | 1      | -     | last applied action                 |
    | 4   | error_integral   | -0.5    | 0.5    | rad s | integral of entry 0 since the last  |
    |     |                  |         |        |       | setpoint change, clamped            |

    No entry is an absolute angle: the yaw axis has no end stop, so a step from 500 to
    545 deg is the same task as one from 0 to 45 deg, and the observation is the same
    too.  Entries are clipped to their bounds.  On the ``lab`` profile the encoder has
    4096 counts/rev (0.088 deg) and the gyro a per-episode bias and white noise.

    ## Rewards

    Each step, with ``e`` the tracking error of the true yaw (rad; of the encoder yaw
    on hardware, where the truth is unknown) and ``a`` the action:

        r = -min(|e|, pi)/pi - 0.05 |a| - 0.1 [|u| >= 0.99 x 24 V]
            + 0.25 exp(-(max(|e| - 0.5 deg, 0) / 2 deg)^2)

    The first term drives tracking, the last rewards being inside the lab's 2 deg
    steady-state band, and the middle ones penalise effort and time at the voltage
    limit.  The bonus is full within half a degree, and effort is paid linearly: the
    few volts that creep the yaw on through its static friction cost about what a
    degree of error does, so a policy gains nothing by creeping after it stops (which
    moves the response's peak to the end of the record).  Each step's reward lies in
    [-1.15, 0.25].

    ## Starting State

    At rest (``psi' = 0``, motors off) at the schedule's starting yaw: ``-45 deg``
    for ``lab_square``, the initial level for ``step``, the offset for ``sine``, and
    uniform in ``[-180, 180] deg`` for ``random_steps``.  ``reset(options={"initial_yaw":
    rad})`` overrides it, and ``options={"schedule": name_or_object}`` replaces the
    schedule for that episode.

    ``reset(seed=s)`` runs the episode of seed ``s``: its plant draw, gyro bias,
    reference, disturbances and sensor noise each come from a stream of its own,
    derived from ``s`` (:mod:`halfquad_gym.streams`), so sub-env ``i`` of a vector env
    reset with ``seed=s`` is this env reset with ``seed=s + i``.  A reset without a
    seed runs the episode that follows the last seed (:func:`~halfquad_gym.streams.following_seed`);
    an env never seeded first seeds itself from its generator.

    ## Episode End

    The yaw axis has no physical limit, so the episode never terminates
    (``terminated`` is always False).  It is truncated after ``episode_seconds``
    (20 s by default), i.e. after ``round(episode_seconds / dt)`` steps, by the
    environment itself, whatever ``dt`` is; the registration has no fixed
    ``max_episode_steps`` (one passed to ``gym.make`` adds a ``TimeLimit`` that may end
    episodes sooner).  Calling ``step`` before ``reset`` or after truncation raises
    ``RuntimeError``.

    ## Arguments

    ```python
    gym.make("HalfQuadYaw-v1", profile="lab", params=None, dt=0.02,
             schedule="random_steps", episode_seconds=20.0, render_mode=None,
             disturbance=None, reward_weights=None, plant=None)
    ```

    * ``profile``: ``"lab"`` (default; friction, encoder and gyro, no thrust lag),
      ``"ideal"`` (the guide's transfer function with saturation only),
      ``"aero2"`` (Quanser's published Aero 2 figures, with its rotor lag),
      ``"randomized"`` (``lab`` with per-episode domain randomisation),
      ``"aero2-randomized"`` (``aero2`` over the spread of the public Aero 2 figures), or
      a ``*.json`` profile file.
    * ``params``: an :class:`~halfquad_gym.AeroParams` replacing the profile's values.
    * ``dt``: control period, s, in [0.001, 0.1].
    * ``schedule``: how each episode's reference (its setpoint, rad) is drawn:
      ``"random_steps"``, ``"step"``, ``"sine"``, ``"lab_square"``, ``"ramp"``, an
      object from :mod:`halfquad_gym.references`, or your own object with
      ``build(rng, duration) -> Schedule`` (and optionally
      ``build_batch(rng, duration, n) -> ScheduleBatch``, which both environments use,
      with row-parallel draws of each episode's own stream; a single env draws a batch of one).
      0.4 named it ``reference``, the name of the setpoint itself; that name still works
      for one release, with a ``DeprecationWarning`` (in reset's options too).
    * ``episode_seconds``: episode length, s.
    * ``render_mode``: ``"human"`` or ``"rgb_array"`` (a top view of the Aero).
    * ``disturbance``: torques on the yaw and sensor faults of every episode
      (:mod:`halfquad_gym.disturbances`: ``TorqueStep``, ``TorqueImpulse``,
      ``RandomTorque``, ``GyroBiasStep``, ``EncoderGlitch``, ``EncoderDrop``, ``OneOf``;
      a list of them, or their dict form), each seeded from the episode's seed; fields
      given as ``(low, high)`` are drawn per episode.  ``reset(options={"disturbance":
      ...})`` replaces it for one episode.  Simulated plants only.
    * ``reward_weights``: a dict of some of ``effort``, ``saturation``, ``precision``,
      ``hold`` and ``overshoot`` (:class:`~halfquad_gym.task.RewardWeights`) to shape the
      reward for training; ``None`` (default) is the task's own reward.
    * ``plant``: a :class:`~halfquad_gym.plant.Plant` to step instead of the simulator
      built from ``profile`` and ``params`` (e.g. a real Aero); its ``dt`` must equal
      ``dt``.

    ``info`` after reset and every step holds ``yaw`` and ``yaw_rate`` (the true state,
    rad, rad/s, where the plant knows it; the encoder yaw and the gyro rate on
    hardware), ``voltage`` (applied, V), ``reference`` (rad), ``time`` (s),
    ``measured_yaw`` (encoder, rad) and ``action_clipped``; with a disturbance, also
    ``disturbance_torque`` (N m, held over the last period).  The reward uses the same
    yaw as ``info["yaw"]``.

    ## Version History

    * v1 (0.2.0): the observation holds no absolute angle (entry 2, the reference, is
      now ``reference_step``, the setpoint's change over the last period), so a policy
      sees the same task from every yaw; the reward's effort term is linear and its
      precision bonus full within 0.5 deg, so creeping after a stop no longer pays.  The
      episode length follows ``episode_seconds / dt`` (v0 was also capped at 1000 steps
      by the registration).
    * v0 (0.1.0): initial release, with the absolute reference as entry 2 and the
      old reward.  The name is no longer registered: ``gym.make("HalfQuadYaw-v0")``
      raises Gymnasium's ``DeprecatedEnv``, naming v1.  Agents trained on 0.1.0 read
      the old observation: loading or resuming such a run is refused, and they must be
      retrained.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, plant: Plant | None = None, **kwargs: Unpack[EnvKwargs]) -> None:
        cfg = EnvConfig.make(self.metadata["render_modes"], **kwargs)
        render_mode = cfg.render_mode
        if plant is not None:
            if kwargs.get("params") is not None:
                raise ValueError("pass either params (for the simulator) or plant, not both")
            if not math.isclose(plant.dt, cfg.dt, rel_tol=1e-12):
                raise ValueError(f"dt={cfg.dt!r} s differs from the plant's control period {plant.dt!r} s")
        self.config = cfg
        self.n_steps = cfg.n_steps
        self.render_mode = render_mode
        if plant is not None and cfg.disturbance is not None:
            raise ValueError("disturbance= acts on the simulated plant; leave it out with plant=")
        self.plant: Plant = plant if plant is not None else simulator(cfg)
        # what the plant adds to info (a simulator's disturbance torque), where it says anything
        self._plant_info = getattr(self.plant, "info", None)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = observation_space(self.plant.params)
        self._renderer = None
        if render_mode is not None:
            from .render import Renderer

            self._renderer = Renderer(render_mode, self.metadata["render_fps"])
        self._k = 0
        self._seeds = EpisodeSeeds.start(1)  # the last seed, and the episodes run since without one
        self._ref: list[float] = []
        self._seg: list[int] = []
        self._track = core.begin(0.0, 0.0, Floats)  # the task's bookkeeping (functional core)
        self._voltage = 0.0
        self._vmax = 0.0
        self._meas = (0.0, 0.0)
        #: yaw and rate for reward, info and frames: true where the plant knows them, measured otherwise
        self._yaw: tuple[float, float] = (0.0, 0.0)

    @property
    def plant_params(self) -> AeroParams:
        """The parameters of this episode's plant."""
        return self.plant.params

    # -- internals -----------------------------------------------------------
    def _read_plant(self) -> None:
        """Fresh sensor readings, and the yaw that reward, info and frames use."""
        self._meas = meas = self.plant.measure()
        truth = self.plant.truth()
        self._yaw = meas if truth is None else truth

    def _hold(self, voltage: float) -> tuple[float, float, float, float]:
        """The plant's side of a period (:func:`~halfquad_gym.core.period`): hold ``voltage``, then read
        (a :class:`~halfquad_gym.core.Reading` as a plain tuple)."""
        self._voltage = u = self.plant.apply(voltage)
        self._read_plant()
        meas = self._meas
        return u, meas[0], meas[1], self._yaw[0]

    def _info(self, clipped: bool = False) -> dict[str, Any]:
        psi, w = self._yaw
        info = {
            "yaw": float(psi),
            "yaw_rate": float(w),
            "voltage": float(self._voltage),
            "reference": float(self._ref[self._k]),
            "time": self._k * self.config.dt,
            "measured_yaw": float(self._meas[0]),
            "action_clipped": bool(clipped),
        }
        if self._plant_info is not None:
            info.update(self._plant_info())
        return info

    # -- Gymnasium API -------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = renamed_schedule(dict(options or {}), "options['reference']", "options['schedule']")
        unknown = sorted(set(options) - {"initial_yaw", "schedule", "disturbance"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: ['disturbance', 'initial_yaw', 'schedule']")
        extra: dict[str, Any] = {}
        if "disturbance" in options:
            if not getattr(self.plant, "takes_disturbance", False):
                raise ValueError("options['disturbance'] acts on the simulated plant, not on this env's plant")
            extra["disturbance"] = make_disturbances(options["disturbance"])
        kind = make_schedule(options["schedule"]) if "schedule" in options else self.config.schedule
        yaw0 = options.get("initial_yaw")
        if yaw0 is not None:
            yaw0 = float(yaw0)
            if not math.isfinite(yaw0):
                raise ValueError(f"initial_yaw must be a finite angle in rad, got {options['initial_yaw']!r}")
        episode, seeds_after = self._seeds.draw(
            np.zeros(1, dtype=np.int64), None if seed is None else [seed], self.np_random
        )
        schedule: Schedule = draw_schedules(kind, episode, self.episode_seconds).row(0)
        ref, seg = schedule.sample(self.dt, self.n_steps)
        self.plant.reset(schedule.initial_yaw if yaw0 is None else yaw0, episode, **extra)
        self._seeds = seeds_after
        self._ref, self._seg = ref.tolist(), seg.tolist()
        self.schedule = schedule
        self._vmax = float(self.plant.params.voltage_limit)
        self._k = 0
        self._voltage = 0.0
        self._read_plant()
        self._track, obs = core.start(self._ref[0], *self._meas, self._yaw[0], Floats)
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = real_actions(action)
        if a.size != 1:
            raise ValueError(f"action must have shape (1,), got shape {a.shape}")
        x = float(a.item())
        if not math.isfinite(x):
            raise ValueError(f"action must be finite, got {x!r}; allowed: a float in [-1, 1]")
        if not self._ref:
            raise RuntimeError("step() called before reset(); call reset() first")
        if self._k >= self.n_steps:
            raise RuntimeError("step() called after the episode was truncated; call reset() first")
        k = self._k + 1
        moved = self._seg[k] != self._seg[k - 1]
        cfg = self.config
        self._track, obs, rew, _, clipped, _ = core.period(
            self._track, self._ref[k], moved, x, self._hold, self._vmax, cfg.dt, cfg.reward_weights, Floats
        )
        self._k = k
        truncated = k >= self.n_steps
        if self.render_mode == "human":
            self.render()
        return obs, rew, False, truncated, self._info(clipped)

    def render(self) -> np.ndarray | None:
        if self._renderer is None:
            gym.logger.warn(f"render() called without a render_mode; pass one of {self.metadata['render_modes']}")
            return None
        k = min(self._k, len(self._ref) - 1) if self._ref else 0
        return self._renderer.draw(
            yaw=float(self._yaw[0]),
            reference=float(self._ref[k]) if self._ref else 0.0,
            voltage=float(self._voltage),
            voltage_limit=float(self.plant.params.voltage_limit),
            time=self._k * self.dt,
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self.plant.close()
