"""``HalfQuadYawVectorEnv``: N half-quadrotors stepped in one numpy call.

A thin layer over the same physics core as the single environment
(:func:`halfquad_gym.dynamics.step` in its array form), the same sensors, references
and reward.  Made by:

    gym.make_vec("HalfQuadYaw-v1", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)

with the single environment's keyword arguments.
"""

from __future__ import annotations

from typing import Any, Unpack

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import core, task
from .backend import Arrays
from .disturbances import make_disturbances
from .params import AeroParams
from .plant import SimulatedPlant
from .references import ScheduleBatch, ScheduleTracker, draw_schedules, make_schedule
from .streams import Episodes, EpisodeSeeds
from .task import ConfigView, EnvConfig, EnvKwargs, renamed_schedule

__all__ = ["HalfQuadYawVectorEnv"]


class HalfQuadYawVectorEnv(ConfigView, gym.vector.VectorEnv):
    """``num_envs`` copies of :class:`~halfquad_gym.env.HalfQuadYawEnv` in lockstep.

    Observations, actions, rewards and ``info`` entries are those of the single
    environment, batched along the first axis.  ``info`` holds arrays ``yaw``,
    ``yaw_rate``, ``voltage``, ``reference``, ``time``, ``measured_yaw`` and
    ``action_clipped`` (and ``disturbance_torque`` with a disturbance).

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    autoreset_mode : AutoresetMode
        ``NEXT_STEP`` (default, like Gymnasium's own vector environments): a
        sub-environment that ended is reset on the following ``step``, whose action
        for it is ignored and which returns its first observation with reward 0.
        ``SAME_STEP``: it is reset within the step that ended it, and the last
        observation is in ``info["final_obs"]`` (used by the SB3 adapter).
    max_episode_steps : int, optional
        Truncate episodes after this many steps if that is sooner than ``episode_seconds``.
    **kwargs
        ``profile``, ``params``, ``dt``, ``reference``, ``episode_seconds``,
        ``render_mode`` and ``disturbance``, as for the single environment (:class:`~halfquad_gym.task.EnvKwargs`).
        ``render_mode="rgb_array"`` draws sub-env 0.

    Notes
    -----
    The plants are one batched :class:`~halfquad_gym.plant.SimulatedPlant`, the same
    code as the single environment's plant.

    ``reset(seed=s)`` runs sub-env ``i``'s episode of seed ``s + i``, and
    ``reset(seed=[s0, s1, ...])`` one seed per sub-env (``None``: its next), as
    Gymnasium's ``SyncVectorEnv`` seeds its sub-envs.  Each sub-env then draws its
    next episodes' seeds from a generator of its own, so sub-env ``i`` runs exactly the
    episodes of a single env reset with ``seed=s + i`` and then without a seed
    (:mod:`halfquad_gym.streams`).  ``reset(options=...)`` accepts ``reset_mask`` (bool array:
    reset only these), ``initial_yaw`` (array, rad), ``reference`` (one reference or
    one per sub-env), ``params`` (one :class:`AeroParams` per sub-env, replacing
    the profile's for that reset) and ``disturbance`` (one spec for every reset
    sub-env, or a list of ``num_envs`` lists or ``None``, one per sub-env).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        **kwargs: Unpack[EnvKwargs],
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        cfg = EnvConfig.make(self.metadata["render_modes"], **kwargs)
        render_mode = cfg.render_mode
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config = cfg
        self.n_steps = cfg.n_steps
        self.render_mode = render_mode
        self.num_envs = n = int(num_envs)
        if max_episode_steps is not None:  # gym.make_vec passes the registered limit
            self.n_steps = min(self.n_steps, int(max_episode_steps))
        self.plant = SimulatedPlant(cfg.profile, cfg.dt, num=n, disturbance=cfg.disturbance, horizon=cfg.n_steps)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.single_observation_space = task.observation_space(cfg.profile.nominal)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._refs = ScheduleTracker(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._t: np.ndarray = np.zeros(n)
        #: the task's bookkeeping of every sub-env (functional core); its arrays are replaced, never written in place
        self._track = core.begin(np.zeros(n), np.zeros(n), Arrays)
        self._voltage: np.ndarray = np.zeros(n)
        self._done = np.zeros(n, dtype=bool)
        # each sub-env's last seed, the unseeded episodes it has run since, and whether it has one
        self._seeds_state = EpisodeSeeds.start(n)
        self._started = False
        self._renderer = None
        if render_mode is not None:
            from .render import Renderer

            self._renderer = Renderer(render_mode, self.metadata["render_fps"])

    @property
    def schedules(self) -> ScheduleTracker:
        """Every sub-env's reference schedule in this episode (read it; :meth:`reset` loads it)."""
        return self._refs

    @property
    def _params(self) -> list[AeroParams]:
        """The plant of each sub-env in this episode."""
        return self.plant.row_params

    # -- internals -----------------------------------------------------------
    def _reset_idx(self, idx: np.ndarray, options: dict[str, Any], seeds: list[int | None] | None = None) -> None:
        """Reset sub-environments ``idx`` in place (state, plant, reference, sensors), with their
        episodes of ``seeds`` (one per sub-env, ``None``: the sub-env's next)."""
        if idx.size == 0:
            return
        # everything that can fail is checked and built before any state changes
        params = options.get("params")
        if params is not None:
            if len(params) != self.num_envs or not all(isinstance(p, AeroParams) for p in params):
                raise ValueError(f"options['params'] must hold one AeroParams per sub-env ({self.num_envs})")
            params = [params[i] for i in idx]
        yaw0 = None
        if options.get("initial_yaw") is not None:
            y = np.asarray(options["initial_yaw"], dtype=float)
            if y.shape not in ((), (self.num_envs,)):
                raise ValueError(
                    f"options['initial_yaw'] must be one angle or {self.num_envs} (one per sub-env), rad; "
                    f"got shape {y.shape}"
                )
            y = np.broadcast_to(y, (self.num_envs,))
            if not np.all(np.isfinite(y)):
                raise ValueError("options['initial_yaw'] must be finite angles in rad")
            yaw0 = y[idx]
        extra: dict[str, Any] = {}
        if "disturbance" in options:
            d = options["disturbance"]
            # one per sub-env: a list of num_envs lists (or None); anything else is every sub-env's
            if isinstance(d, list) and d and all(isinstance(x, (list, tuple)) or x is None for x in d):
                if len(d) != self.num_envs:
                    raise ValueError(
                        f"options['disturbance'] per sub-env must hold {self.num_envs} lists (or "
                        f"None), one per sub-env; got {len(d)}"
                    )
                extra["disturbance"] = [make_disturbances(d[i]) for i in idx]
            else:
                extra["disturbance"] = make_disturbances(d)
        episodes, seeds_after = self._seeds_state.draw(idx, seeds, self.np_random)
        batch = self._draw_schedules(idx, options.get("schedule", self.config.schedule), episodes)
        self.plant.reset(batch.initial_yaw if yaw0 is None else yaw0, episodes, rows=idx, params=params, **extra)
        self._seeds_state = seeds_after
        self._refs.load(idx, batch)
        self._k[idx] = 0
        # a copy: the voltage is in info
        self._voltage = self._voltage.copy()
        self._voltage[idx] = 0.0
        self._t = self._k * self.dt
        self._refs.restart(idx, self._t, self.dt)
        r = self._refs.current(self._t)
        fresh = core.begin(r[idx], self.plant.state.psi[idx], Arrays)
        track = [np.array(x, dtype=float, copy=True) for x in self._track]  # the old ones may be in info or obs
        for full, part in zip(track, fresh, strict=True):
            full[idx] = part
        track[0] = r  # the setpoint of every sub-env, at its own time
        self._track = core.Track(*track)

    def _draw_schedules(self, idx: np.ndarray, kinds: Any, episodes: Episodes) -> ScheduleBatch:
        """The schedules of sub-envs ``idx`` for this reset, each from its own episode's stream."""
        if isinstance(kinds, (list, tuple)):
            if len(kinds) != self.num_envs:
                raise ValueError(f"options['schedule'] must be one schedule or {self.num_envs} of them")
            every = [make_schedule(r) for r in kinds]  # all checked, as a reset of all would
            return ScheduleBatch.of(
                [draw_schedules(every[i], episodes.row(j), self.episode_seconds).row(0) for j, i in enumerate(idx)]
            )
        return draw_schedules(make_schedule(kinds), episodes, self.episode_seconds)

    def _obs(self) -> np.ndarray:
        return core.observe(self._track, *self.plant.meas, Arrays)

    def _hold(self, voltage: np.ndarray) -> core.Reading:
        """The plants' side of a period (:func:`~halfquad_gym.core.period`): hold ``voltage``, then read."""
        self._voltage = u = self.plant.apply(voltage)
        enc, rate = self.plant.measure()
        return core.Reading(u, enc, rate, self.plant.state.psi)

    def _info(self, clipped: np.ndarray) -> dict[str, np.ndarray]:
        # Fresh arrays each step, never written in place afterwards: no copies needed.
        psi, w = self.plant.truth()
        return {
            "yaw": psi,
            "yaw_rate": w,
            "voltage": self._voltage,
            "reference": self._track.reference,
            "time": self._t,
            "measured_yaw": self.plant.meas[0],
            "action_clipped": clipped,
            **({"disturbance_torque": self.plant.torque} if self.plant.trace is not None else {}),
        }

    # -- Gymnasium API -------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = self._seeds(seed)
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        options = renamed_schedule(dict(options or {}), "options['reference']", "options['schedule']")
        allowed = {"reset_mask", "initial_yaw", "schedule", "params", "disturbance"}
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: {sorted(allowed)}")
        mask = options.get("reset_mask")
        if mask is None:
            idx = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != bool:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if not self._started and not mask.all():
                raise RuntimeError("the first reset() must reset every sub-environment (no reset_mask)")
            idx = np.flatnonzero(mask)
        self._reset_idx(idx, options, seeds)
        self._started = True
        self._done[idx] = False
        self.plant.measure()
        return self._obs(), self._info(np.zeros(self.num_envs, dtype=bool))

    def _seeds(self, seed: Any) -> list[int | None] | None:
        """One seed per sub-env (or None) from ``reset``'s ``seed``: an int ``s`` gives ``s + i``."""
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            return [int(seed) + i for i in range(self.num_envs)]
        seq = list(seed) if isinstance(seed, (list, tuple)) else None
        if (
            seq is None
            or len(seq) != self.num_envs
            or not all(
                s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 0) for s in seq
            )
        ):
            raise ValueError(
                f"seed must be None, a non-negative integer, or a list of {self.num_envs} of them (or None, "
                f"one per sub-env); got {seed!r}"
            )
        return [None if s is None else int(s) for s in seq]

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        a = task.real_actions(actions).astype(np.float64, copy=False)
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1), got {a.shape}")
        a = a.reshape(self.num_envs)
        if not (a.min() >= -1.0 and a.max() <= 1.0):  # the usual case skips this; nan does not
            bad = ~np.isfinite(a)
            if bad.any():
                raise ValueError(
                    f"actions must be finite; sub-environment(s) {np.flatnonzero(bad).tolist()} got "
                    f"{a[bad].tolist()}; allowed: floats in [-1, 1]"
                )
        self._k += 1
        self._t = t = self._k * self.dt
        changed = self._refs.tick(t, self.dt)
        self._track, obs, rew, _, clipped, _ = core.period(
            self._track,
            self._refs.current(t),
            changed,
            a,
            self._hold,
            self.plant.voltage_limit,
            self.dt,
            self.config.reward_weights,
            Arrays,
        )
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = self._k >= self.n_steps
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            prev = self._done
            if prev.any():
                rows = np.flatnonzero(prev)
                self._reset_idx(rows, {})
                self.plant.measure(rows)
                obs = self._obs()
                rew = np.where(prev, 0.0, rew)
                truncated = truncated & ~prev
                clipped = clipped & ~prev
            self._done = terminated | truncated
            return obs, rew, terminated, truncated, self._info(clipped)
        # SAME_STEP
        done = terminated | truncated
        if not done.any():
            return obs, rew, terminated, truncated, self._info(clipped)
        final_obs, final_info = obs, self._info(clipped)
        rows = np.flatnonzero(done)
        self._reset_idx(rows, {})
        self.plant.measure(rows)
        info: dict[str, Any] = self._info(clipped & ~done)
        info.update(final_obs=final_obs, final_info=final_info, _final_obs=done.copy(), _final_info=done.copy())
        return self._obs(), rew, terminated, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]  # one frame, of sub-env 0
        """A frame of sub-environment 0 (not one per sub-env)."""
        if self._renderer is None:
            gym.logger.warn(f"render() called without a render_mode; pass one of {self.metadata['render_modes']}")
            return None
        return self._renderer.draw(
            yaw=float(self.plant.state.psi[0]),
            reference=float(self._track.reference[0]),
            voltage=float(self._voltage[0]),
            voltage_limit=self._params[0].voltage_limit,
            time=float(self._k[0] * self.dt),
        )

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
