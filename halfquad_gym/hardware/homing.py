"""Homing: bringing the yaw to rest at an episode's initial yaw (a hardware reset), and its servo.

:func:`wait_still` holds 0 V until the yaw is at rest; :func:`home` brings it to the
target with a homing policy (:class:`HomingServo` by default), stepping the task's own
period (:func:`halfquad_gym.core.period`), so that the policy sees the environment's
observation.  Both are bounded in time and raise :class:`HomingError` at 0 V.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import core
from ..backend import Floats
from ..params import AeroParams, validate_dt
from ..task import TASK_WEIGHTS, columns, setpoint_moved
from ..units import DEG
from .errors import HomingError

__all__ = ["HomingServo", "wait_still", "home"]


class HomingServo:
    """The built-in homing controller of a reset: PID by pole placement on the nominal model.

    With ``w' = -a w + b u`` (``a = Dy/Jy``, ``b = -2 Kyp/Jy``) and
    ``u = Kp e - Kd w + Ki int e``, the closed loop's characteristic polynomial is
    ``s^3 + (a + b Kd) s^2 + b Kp s + b Ki``; the gains put its three roots at ``-p``.
    The integral acts within ``band`` of the target only (it breaks the static friction
    near the end), and stops while the command saturates.  An SB3-style policy on the
    environment's observation; ``state`` is ``[integral]`` per row.
    Any other policy can home instead (``homing=``), e.g. the LQI baseline; but its
    integral acts only within 0.9 deg (tuned for the step specs), so on ``lab`` it stops
    about 1 deg short of a target 30 deg away, outside the default 0.5 deg
    ``homing_tolerance_deg``.
    """

    def __init__(self, params: AeroParams, dt: float, pole: float = 3.0, band: float = math.radians(5.0)) -> None:
        a = params.Dy / params.Jy
        b = -2.0 * params.Kyp / params.Jy
        self.kd = (3.0 * pole - a) / b
        self.kp = 3.0 * pole**2 / b
        self.ki = pole**3 / b
        self.dt = validate_dt(dt)
        self.band = band
        self.voltage_limit = params.voltage_limit

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        e, w = columns(o)[:2]
        st = np.zeros(o.shape[0]) if state is None else np.array(state, dtype=float).reshape(o.shape[0])
        z = np.where(setpoint_moved(o), 0.0, st)  # a new target restarts it
        z_try = np.where(np.abs(e) <= self.band, z + e * self.dt, z)
        u = self.kp * e - self.kd * w + self.ki * z_try
        z = np.where(np.abs(u) > self.voltage_limit, z, z_try)
        u = np.clip(self.kp * e - self.kd * w + self.ki * z, -self.voltage_limit, self.voltage_limit)
        return (u / self.voltage_limit).astype(np.float32).reshape(-1, 1), z[:, None]


def wait_still(plant: Any) -> None:
    """0 V on ``plant`` (a :class:`~halfquad_gym.hardware.HardwarePlant`) until the yaw rate stays below
    ``still_rate_deg`` and the yaw within 3 counts for ``still_time``."""
    closed, plant._closed_loop = plant._closed_loop, False  # 0 V answers nothing: a late period costs nothing
    try:
        _settle(plant)
    finally:
        plant._closed_loop = closed


def _settle(plant: Any) -> None:
    c = plant.config
    q = 2.0 * math.pi / c.counts_per_rev
    yaw, rate = plant.measure()
    t, held, anchor = 0.0, 0.0, yaw
    while held < c.still_time:
        plant.apply(0.0)
        yaw, rate = plant.measure()
        t += plant.dt
        if abs(rate) < c.still_rate_deg * DEG and abs(yaw - anchor) <= 3 * q:
            held += plant.dt
        else:
            held, anchor = 0.0, yaw
        if t > c.settle_timeout:
            plant._quiet_zero()
            raise HomingError(
                f"the yaw did not come to rest within settle_timeout={c.settle_timeout:g} s "
                f"(rate {rate / DEG:.1f} deg/s); outputs set to 0 V"
            )


def home(plant: Any, target: float) -> None:
    """Bring the yaw of ``plant`` to ``target`` (rad) with its homing policy, bounded in time and voltage."""
    c = plant.config
    policy = plant.homing if plant.homing is not None else HomingServo(plant.params, plant.dt)
    vh = min(c.homing_voltage, c.voltage_limit)

    def hold(voltage: float) -> tuple[float, float, float, float]:  # within the homing's voltage
        u = plant.apply(max(-vh, min(vh, voltage)))
        yaw, rate = plant.measure()
        return u, yaw, rate, yaw

    # the environment's own period, towards a fixed target: its observation and integral
    yaw, rate = plant.measure()
    track, obs = core.start(target, yaw, rate, yaw, Floats)
    state, t, held = None, 0.0, 0.0
    start = np.ones(1, dtype=bool)
    while held < c.still_time:
        action, state = policy.predict(obs[None, :], state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        a = float(np.asarray(action, dtype=float).reshape(-1)[0])
        a = a if math.isfinite(a) else 0.0
        track, obs, *_ = core.period(
            track, target, False, a, hold, plant.params.voltage_limit, plant.dt, TASK_WEIGHTS, Floats
        )
        yaw, rate = plant.measure()
        t += plant.dt
        near = abs(target - yaw) <= c.homing_tolerance_deg * DEG and abs(rate) < c.still_rate_deg * DEG
        held = held + plant.dt if near else 0.0
        if t > c.homing_timeout:
            plant._quiet_zero()
            raise HomingError(
                f"homing to {math.degrees(target):.1f} deg did not settle within homing_timeout="
                f"{c.homing_timeout:g} s (yaw {math.degrees(yaw):.1f} deg); outputs set to 0 V"
            )
    plant.apply(0.0)
