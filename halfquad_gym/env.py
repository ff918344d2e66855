"""``HalfQuadYaw-v0``: yaw tracking on the Quanser Aero half-quadrotor."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import dynamics, sensors
from .metrics import SATURATION_FRACTION
from .params import AeroParams, get_profile, sample_params, validate_dt
from .references import Schedule, make_reference

__all__ = ["HalfQuadYawEnv", "reward", "observation_space", "configure", "OBS_NAMES", "REWARD_WEIGHTS"]

#: Names of the observation entries, in order.
OBS_NAMES = ("error", "gyro_rate", "reference", "prev_action", "error_integral")
#: Bounds of the observation entries that are not set by the sensors themselves.
ANGLE_BOUND = 4.0 * math.pi  # rad
INTEGRAL_BOUND = 0.5  # rad s
#: Weights of the reward terms (see the class docstring).
REWARD_WEIGHTS = {"effort": 0.01, "saturation": 0.1, "precision": 0.25}
PRECISION_SCALE = math.radians(2.0)  # rad; the lab's e_ss spec


def observation_space(params: AeroParams) -> spaces.Box:
    """The observation space for plants with the sensors of ``params``."""
    g = float(params.gyro_range) if math.isfinite(params.gyro_range) else 100.0
    high = np.array([ANGLE_BOUND, g, ANGLE_BOUND, 1.0, INTEGRAL_BOUND], dtype=np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


def reward(error, action, saturated):
    """Per-step reward; floats or arrays.

    ``-min(|e|, pi)/pi - 0.01 a^2 - 0.1 [saturated] + 0.25 exp(-(e / 2 deg)^2)``, with ``e``
    the true tracking error (rad), ``a`` the normalised action, and ``saturated`` 1 when
    the applied voltage is at 99 % of the limit or beyond (as the metrics count it).  It lies in
    ``[-1.11, 0.25]``.
    """
    w = REWARD_WEIGHTS
    # exp(-x^2) < 1e-26 beyond x^2 = 60, where it no longer changes the sum (the first
    # term is then below -0.08), so its argument is cut there (numpy's exp is several
    # times slower on arguments that underflow), or the term skipped.
    if not isinstance(error, np.ndarray):
        ae = min(abs(error), math.pi)
        x = ae / PRECISION_SCALE
        bonus = math.exp(-min(x * x, 60.0))
        return -ae / math.pi - w["effort"] * action * action - w["saturation"] * saturated + w["precision"] * bonus
    # the same sum, term by term in place (the vector env's hot path)
    ae = np.abs(error)
    np.minimum(ae, math.pi, out=ae)
    x = ae / PRECISION_SCALE
    x *= x
    near = x < 60.0
    if 4 * np.count_nonzero(near) < x.size:  # few rows near their setpoint: exp only there
        i = near.nonzero()[0]
        bonus = np.zeros_like(x)
        bonus[i] = np.exp(-x[i])
        x = bonus
    else:
        np.minimum(x, 60.0, out=x)
        np.negative(x, out=x)
        np.exp(x, out=x)
    x *= w["precision"]
    r = np.divide(ae, -math.pi, out=ae)
    t = w["effort"] * action
    t *= action
    r -= t
    r -= np.multiply(saturated, w["saturation"], out=t)
    r += x
    return r


def _clamp(x: float, bound: float) -> float:
    return bound if x > bound else (-bound if x < -bound else x)


def configure(env, profile, params, dt, reference, episode_seconds, render_mode) -> None:
    """Validate and set the keyword arguments the single and the vector environment share."""
    nominal = get_profile(profile)
    if params is not None:
        if not isinstance(params, AeroParams):
            raise ValueError(f"params must be an AeroParams, got {type(params).__name__}")
        nominal = params
    if render_mode is not None and render_mode not in env.metadata["render_modes"]:
        raise ValueError(f"render_mode={render_mode!r}; allowed: {env.metadata['render_modes']} or None")
    if not (isinstance(episode_seconds, (int, float)) and 0 < episode_seconds < math.inf):
        raise ValueError(f"episode_seconds must be a positive number of seconds, got {episode_seconds!r}")
    env.profile = profile
    env.nominal = nominal
    env.dt = validate_dt(dt)
    env.reference = make_reference(reference)
    env.episode_seconds = float(episode_seconds)
    env.n_steps = int(round(env.episode_seconds / env.dt))
    env.render_mode = render_mode


class HalfQuadYawEnv(gym.Env):
    r"""Yaw tracking on the Quanser Aero in its half-quadrotor configuration.

    ## Description

    The Aero's pitch axis is locked and both rotors face down, so one voltage ``u``
    on both motors turns the yaw ``psi`` (lab guide, section 2)::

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
    | 2   | reference        | -4 pi   | 4 pi   | rad   | setpoint                            |
    | 3   | prev_action      | -1      | 1      | -     | last applied action                 |
    | 4   | error_integral   | -0.5    | 0.5    | rad s | integral of entry 0 since the last  |
    |     |                  |         |        |       | setpoint change, clamped            |

    Entries are clipped to their bounds.  On the ``lab`` profile the encoder has
    4096 counts/rev (0.088 deg) and the gyro a per-episode bias and white noise.

    ## Rewards

    Each step, with ``e`` the true tracking error (rad) and ``a`` the action::

        r = -min(|e|, pi)/pi - 0.01 a^2 - 0.1 [|u| >= 0.99 x 24 V] + 0.25 exp(-(e / 2 deg)^2)

    The first term drives tracking, the last rewards being inside the lab's 2 deg
    steady-state band, and the middle ones penalise effort and time at the voltage
    limit.  Each step's reward lies in [-1.11, 0.25].

    ## Starting State

    At rest (``psi' = 0``, motors off) at the reference's starting yaw: ``-45 deg``
    for ``lab_square``, the initial level for ``step``, the offset for ``sine``, and
    uniform in ``[-180, 180] deg`` for ``random_steps``.  ``reset(options={"initial_yaw":
    rad})`` overrides it, and ``options={"reference": name_or_object}`` replaces the
    reference for that episode.

    ## Episode End

    The yaw axis has no physical limit, so the episode never terminates
    (``terminated`` is always False).  It is truncated after ``episode_seconds``
    (20 s by default) by the environment itself, and after 1000 steps by the
    registered ``TimeLimit``; pass ``max_episode_steps`` to ``gym.make`` when you
    change ``dt``.

    ## Arguments

    ```python
    gym.make("HalfQuadYaw-v0", profile="lab", params=None, dt=0.02,
             reference="random_steps", episode_seconds=20.0, render_mode=None)
    ```

    * ``profile``: ``"lab"`` (default; friction, thrust lag, encoder and gyro),
      ``"ideal"`` (the guide's transfer function with saturation only) or
      ``"randomized"`` (``lab`` with per-episode domain randomisation).
    * ``params``: an :class:`~halfquad_gym.AeroParams` replacing the profile's values.
    * ``dt``: control period, s, in [0.001, 0.1].
    * ``reference``: ``"random_steps"``, ``"step"``, ``"sine"``, ``"lab_square"``, an
      object from :mod:`halfquad_gym.references`, or your own object with
      ``build(rng, duration) -> Schedule`` (and optionally
      ``build_batch(rng, duration, n) -> ScheduleBatch``, which the vector
      environment uses for resets of many sub-envs).
    * ``episode_seconds``: episode length, s.
    * ``render_mode``: ``"human"`` or ``"rgb_array"`` (a top view of the Aero).

    ``info`` after reset and every step holds ``yaw`` and ``yaw_rate`` (true state,
    rad, rad/s), ``voltage`` (applied, V), ``reference`` (rad), ``time`` (s),
    ``measured_yaw`` (encoder, rad) and ``action_clipped``.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        profile: str = "lab",
        params: AeroParams | None = None,
        dt: float = 0.02,
        reference: Any = "random_steps",
        episode_seconds: float = 20.0,
        render_mode: str | None = None,
    ) -> None:
        configure(self, profile, params, dt, reference, episode_seconds, render_mode)
        nominal = self.nominal
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = observation_space(nominal)
        self._renderer = None
        self._set_plant(nominal)
        self._state = dynamics.rest_state(0.0)
        self._k = 0
        self._ref: list[float] = [0.0]
        self._seg: list[int] = [0]
        self._bias = 0.0
        self._prev_action = 0.0
        self._integral = 0.0
        self._voltage = 0.0
        self._meas = (0.0, 0.0)

    # -- internals -----------------------------------------------------------
    def _set_plant(self, params: AeroParams) -> None:
        self.plant_params = params
        self._plant = dynamics.plant_coefficients(params, self.dt)
        self._q = params.encoder_resolution
        self._noise = float(params.gyro_noise_std)
        self._range = float(params.gyro_range)
        self._vmax = float(params.voltage_limit)
        self._vsat = SATURATION_FRACTION * self._vmax  # as the metrics count it

    def _measure(self) -> tuple[float, float]:
        psi, w, _ = self._state
        return (
            sensors.encoder(psi, self._q),
            sensors.gyro(w, self._bias, self._noise, self._range, self.np_random),
        )

    def _obs(self) -> np.ndarray:
        # the gyro, the action and the integral are bounded at their source
        r = self._ref[self._k]
        e = _clamp(r - self._meas[0], ANGLE_BOUND)
        return np.array([e, self._meas[1], _clamp(r, ANGLE_BOUND), self._prev_action, self._integral], dtype=np.float32)

    def _info(self, clipped: bool = False) -> dict[str, Any]:
        psi, w, _ = self._state
        return {
            "yaw": float(psi),
            "yaw_rate": float(w),
            "voltage": float(self._voltage),
            "reference": float(self._ref[self._k]),
            "time": self._k * self.dt,
            "measured_yaw": float(self._meas[0]),
            "action_clipped": bool(clipped),
        }

    # -- Gymnasium API -------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"initial_yaw", "reference"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: ['initial_yaw', 'reference']")
        reference = make_reference(options["reference"]) if "reference" in options else self.reference
        if self.profile == "randomized":
            self._set_plant(sample_params(self.nominal, self.np_random))
        schedule: Schedule = reference.build(self.np_random, self.episode_seconds)
        yaw0 = schedule.initial_yaw
        if options.get("initial_yaw") is not None:
            yaw0 = float(options["initial_yaw"])
            if not math.isfinite(yaw0):
                raise ValueError(f"initial_yaw must be a finite angle in rad, got {options['initial_yaw']!r}")
        ref, seg = schedule.sample(self.dt, self.n_steps)
        self._ref, self._seg = ref.tolist(), seg.tolist()
        self.schedule = schedule
        self._bias = sensors.draw_gyro_bias(self.plant_params, self.np_random)
        self._state = dynamics.rest_state(yaw0)
        self._k = 0
        self._prev_action = 0.0
        self._integral = 0.0
        self._voltage = 0.0
        self._meas = self._measure()
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._info()

    def step(self, action):
        a = action if isinstance(action, np.ndarray) else np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise ValueError(f"action must have shape (1,), got shape {a.shape}")
        x = float(a.item())
        if not math.isfinite(x):
            raise ValueError(f"action must be finite, got {x!r}; allowed: a float in [-1, 1]")
        if self._k >= self.n_steps:
            raise RuntimeError("step() called after the episode was truncated; call reset() first")
        clipped = x > 1.0 or x < -1.0
        if clipped:
            x = 1.0 if x > 1.0 else -1.0
        self._state, u = dynamics.step(self._plant, self._state, x * self._vmax)
        self._voltage = u
        self._k += 1
        k = self._k
        if self._seg[k] != self._seg[k - 1]:
            self._integral = 0.0
        self._meas = self._measure()
        r = self._ref[k]
        err_meas = r - self._meas[0]
        integ = self._integral + err_meas * self.dt
        self._integral = INTEGRAL_BOUND if integ > INTEGRAL_BOUND else max(integ, -INTEGRAL_BOUND)
        self._prev_action = x
        saturated = 1.0 if abs(u) >= self._vsat else 0.0
        rew = reward(r - self._state.psi, x, saturated)
        truncated = k >= self.n_steps
        if self.render_mode == "human":
            self.render()
        return self._obs(), rew, False, truncated, self._info(clipped)

    def render(self):
        from .render import draw_for

        return draw_for(
            self,
            yaw=float(self._state.psi),
            reference=float(self._ref[self._k]),
            voltage=float(self._voltage),
            voltage_limit=self._vmax,
            time=self._k * self.dt,
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
