"""``HalfQuadYawVectorEnv``: N half-quadrotors stepped in one numpy call.

A thin layer over the same physics core as the single environment
(:func:`halfquad_gym.dynamics.step` in its array form), the same sensors, references
and reward.  Made by::

    gym.make_vec("HalfQuadYaw-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)

with the single environment's keyword arguments.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import dynamics, sensors
from .env import ANGLE_BOUND, INTEGRAL_BOUND, configure, observation_space, reward
from .metrics import SATURATION_FRACTION
from .params import AeroParams, sample_params, sample_params_batch
from .references import BatchSchedule, ScheduleBatch, build_batch, make_reference

__all__ = ["HalfQuadYawVectorEnv", "SEQUENTIAL_ROWS"]

#: Resets of at most this many sub-envs draw their plants and references episode by
#: episode, in the single environment's order of random draws (the training runs of
#: small batches stay those of earlier versions); larger resets draw them
#: row-parallel (``sample_params_batch``, ``build_batch``), the same laws at a
#: fraction of the cost.
SEQUENTIAL_ROWS = 64


def _bound(x: np.ndarray, bound: float, out: np.ndarray | None = None) -> np.ndarray:
    """``clip(x, -bound, bound)``, into ``out`` if given (two ufuncs: cheaper than np.clip)."""
    return np.minimum(np.maximum(x, -bound), bound, out=out)


class HalfQuadYawVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of :class:`~halfquad_gym.env.HalfQuadYawEnv` in lockstep.

    Observations, actions, rewards and ``info`` entries are those of the single
    environment, batched along the first axis.  ``info`` holds arrays ``yaw``,
    ``yaw_rate``, ``voltage``, ``reference``, ``time``, ``measured_yaw`` and
    ``action_clipped``.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    profile, params, dt, reference, episode_seconds, render_mode
        As for the single environment.  ``render_mode="rgb_array"`` draws sub-env 0.
    autoreset_mode : AutoresetMode
        ``NEXT_STEP`` (default, like Gymnasium's own vector environments): a
        sub-environment that ended is reset on the following ``step``, whose action
        for it is ignored and which returns its first observation with reward 0.
        ``SAME_STEP``: it is reset within the step that ended it, and the last
        observation is in ``info["final_obs"]`` (used by the SB3 adapter).

    Notes
    -----
    ``reset(seed=s)`` seeds one generator for the whole batch (as Gymnasium's
    ``CartPoleVectorEnv``).  ``reset(options=...)`` accepts ``reset_mask`` (bool array:
    reset only these), ``initial_yaw`` (array, rad), ``reference`` (one reference or
    one per sub-env) and ``params`` (one :class:`AeroParams` per sub-env, replacing
    the profile's for that reset).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        profile: str = "lab",
        params: AeroParams | None = None,
        dt: float = 0.02,
        reference: Any = "random_steps",
        episode_seconds: float = 20.0,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
    ) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        configure(self, profile, params, dt, reference, episode_seconds, render_mode)
        nominal = self.nominal
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = int(num_envs)
        if max_episode_steps is not None:  # gym.make_vec passes the registered limit
            self.n_steps = min(self.n_steps, int(max_episode_steps))
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.single_observation_space = observation_space(nominal)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        n = self.num_envs
        self._params: list[AeroParams] = [nominal] * n
        self._plant = dynamics.plant_coefficients(self._params, self.dt)
        self._refs = BatchSchedule(n)
        self._state = dynamics.rest_state(np.zeros(n))
        self._k = np.zeros(n, dtype=np.int64)
        self._t = np.zeros(n)
        self._r = np.zeros(n)
        self._bias = np.zeros(n)
        self._prev_action = np.zeros(n)
        self._integral = np.zeros(n)
        self._voltage = np.zeros(n)
        self._meas = (np.zeros(n), np.zeros(n))
        self._done = np.zeros(n, dtype=bool)
        self._renderer = None
        self._sensor_arrays()

    # -- internals -----------------------------------------------------------
    def _sensor_arrays(self) -> None:
        """Per-plant sensor and voltage constants: one float where the batch shares it
        (cheaper to broadcast), else one value per sub-env."""
        p = self._params

        def per_plant(values):
            arr = np.array(values, dtype=float)
            return float(arr[0]) if np.all(arr == arr[0]) else arr

        self._q = per_plant([x.encoder_resolution for x in p])
        self._noise = per_plant([x.gyro_noise_std for x in p])
        self._range = per_plant([x.gyro_range for x in p])
        self._vmax = per_plant([x.voltage_limit for x in p])
        self._vsat = SATURATION_FRACTION * self._vmax

    def _reset_idx(self, idx: np.ndarray, options: dict[str, Any]) -> None:
        """Reset sub-environments ``idx`` in place (state, plant, reference, sensors)."""
        if idx.size == 0:
            return
        rng = self.np_random
        # everything that can fail is checked and built before any state changes
        rows = self._draw_params(idx, options.get("params"), rng)
        batch = self._draw_schedules(idx, options.get("reference", self.reference), rng)
        self._refs.check(batch)
        yaw0 = batch.initial_yaw
        if options.get("initial_yaw") is not None:
            y = np.broadcast_to(np.asarray(options["initial_yaw"], dtype=float), (self.num_envs,))
            if not np.all(np.isfinite(y)):
                raise ValueError("options['initial_yaw'] must be finite angles in rad")
            yaw0 = y[idx]
        if rows is not None:
            params = list(self._params)
            for i, p in zip(idx, rows, strict=True):
                params[i] = p
            self._plant = dynamics.plant_coefficients(params, self.dt)
            self._params = params
            self._sensor_arrays()
        self._refs.load(idx, batch)
        psi, w, v = (np.array(x, dtype=float, copy=True) for x in self._state)
        psi[idx], w[idx], v[idx] = yaw0, 0.0, 0.0
        self._state = dynamics.PlantState(psi, w, v)
        self._bias[idx] = sensors.draw_gyro_bias([self._params[i] for i in idx], rng)
        self._k[idx] = 0
        # copies: the previous action may be the caller's array, the voltage is in info
        self._prev_action = self._prev_action.copy()
        self._prev_action[idx] = 0.0
        self._integral[idx] = 0.0
        self._voltage = self._voltage.copy()
        self._voltage[idx] = 0.0
        self._t = self._k * self.dt
        self._refs.restart(idx, self._t, self.dt)
        self._r = self._refs.current(self._t)

    def _draw_params(self, idx: np.ndarray, new_params, rng) -> list[AeroParams] | None:
        """The plants of sub-envs ``idx`` for this reset, or None to keep theirs."""
        if new_params is not None:
            if len(new_params) != self.num_envs or not all(isinstance(p, AeroParams) for p in new_params):
                raise ValueError(f"options['params'] must hold one AeroParams per sub-env ({self.num_envs})")
            return [new_params[i] for i in idx]
        if self.profile != "randomized":
            return None
        if idx.size <= SEQUENTIAL_ROWS:
            return [sample_params(self.nominal, rng) for _ in idx]
        return sample_params_batch(self.nominal, rng, idx.size)

    def _draw_schedules(self, idx: np.ndarray, refs, rng) -> ScheduleBatch:
        """The reference schedules of sub-envs ``idx`` for this reset."""
        if isinstance(refs, (list, tuple)):
            if len(refs) != self.num_envs:
                raise ValueError(f"options['reference'] must be one reference or {self.num_envs} of them")
            every = [make_reference(r) for r in refs]  # all checked, as a reset of all would
            per_env = [every[i] for i in idx]
        elif idx.size <= SEQUENTIAL_ROWS:
            per_env = [make_reference(refs)] * idx.size
        else:
            return build_batch(make_reference(refs), rng, self.episode_seconds, idx.size)
        return ScheduleBatch.of([r.build(rng, self.episode_seconds) for r in per_env])

    def _measure(self, mask: np.ndarray | None = None) -> None:
        """Fresh sensor readings: all rows, or only the rows of ``mask`` (just reset)."""
        if mask is None:
            enc = sensors.encoder(self._state.psi, self._q)
            gyr = sensors.gyro(self._state.omega, self._bias, self._noise, self._range, self.np_random)
            self._meas = (enc, gyr)
            return
        idx = np.flatnonzero(mask)

        def rows(x):
            return x[idx] if isinstance(x, np.ndarray) else x

        enc = sensors.encoder(self._state.psi[idx], rows(self._q))
        omega, bias = self._state.omega[idx], self._bias[idx]
        gyr = sensors.gyro(omega, bias, rows(self._noise), rows(self._range), self.np_random)
        e, g = self._meas[0].copy(), self._meas[1].copy()
        e[idx], g[idx] = enc, gyr
        self._meas = (e, g)

    def _obs(self) -> np.ndarray:
        enc, gyr = self._meas
        obs = np.empty((self.num_envs, 5), dtype=np.float32)
        _bound(self._r - enc, ANGLE_BOUND, obs[:, 0])
        obs[:, 1] = gyr
        if self._refs.max_abs <= ANGLE_BOUND:
            obs[:, 2] = self._r
        else:
            _bound(self._r, ANGLE_BOUND, obs[:, 2])
        obs[:, 3] = self._prev_action
        obs[:, 4] = self._integral
        return obs

    def _info(self, clipped: np.ndarray) -> dict[str, np.ndarray]:
        # Fresh arrays each step, never written in place afterwards: no copies needed.
        return {
            "yaw": self._state.psi,
            "yaw_rate": self._state.omega,
            "voltage": self._voltage,
            "reference": self._r,
            "time": self._t,
            "measured_yaw": self._meas[0],
            "action_clipped": clipped,
        }

    # -- Gymnasium API -------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        allowed = {"reset_mask", "initial_yaw", "reference", "params"}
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
            idx = np.flatnonzero(mask)
        self._reset_idx(idx, options)
        self._done[idx] = False
        self._measure()
        return self._obs(), self._info(np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"actions must have shape ({self.num_envs}, 1), got {a.shape}")
        a = a.reshape(self.num_envs)
        if np.abs(a).max() <= 1.0:  # the usual case; false for nan too
            clipped = np.zeros(self.num_envs, dtype=bool)
        else:
            bad = ~np.isfinite(a)
            if bad.any():
                raise ValueError(
                    f"actions must be finite; sub-environment(s) {np.flatnonzero(bad).tolist()} got "
                    f"{a[bad].tolist()}; allowed: floats in [-1, 1]"
                )
            clipped = np.abs(a) > 1.0
            a = np.clip(a, -1.0, 1.0)
        self._state, u = dynamics.step(self._plant, self._state, a * self._vmax)
        self._voltage = u
        self._k += 1
        self._t = t = self._k * self.dt
        changed = self._refs.tick(t, self.dt)
        if changed.any():
            self._integral[changed] = 0.0
        self._r = self._refs.current(t)
        self._measure()
        self._integral = _bound(self._integral + (self._r - self._meas[0]) * self.dt, INTEGRAL_BOUND)
        self._prev_action = a
        rew = reward(self._r - self._state.psi, a, np.abs(u) >= self._vsat)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = self._k >= self.n_steps
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            prev = self._done
            if prev.any():
                self._reset_idx(np.flatnonzero(prev), {})
                self._measure(prev)
                rew = np.where(prev, 0.0, rew)
                truncated = truncated & ~prev
                clipped = clipped & ~prev
            self._done = terminated | truncated
            return self._obs(), rew, terminated, truncated, self._info(clipped)
        # SAME_STEP
        done = terminated | truncated
        if not done.any():
            return self._obs(), rew, terminated, truncated, self._info(clipped)
        final_obs, final_info = self._obs(), self._info(clipped)
        self._reset_idx(np.flatnonzero(done), {})
        self._measure(done)
        info = self._info(clipped & ~done)
        info.update(final_obs=final_obs, final_info=final_info, _final_obs=done.copy(), _final_info=done.copy())
        return self._obs(), rew, terminated, truncated, info

    def render(self):
        """A frame of sub-environment 0."""
        from .render import draw_for

        return draw_for(
            self,
            yaw=float(self._state.psi[0]),
            reference=float(self._r[0]),
            voltage=float(self._voltage[0]),
            voltage_limit=self._params[0].voltage_limit,
            time=float(self._k[0] * self.dt),
        )

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
