"""Homing: the servo that brings the yaw to rest at an episode's initial yaw."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..params import AeroParams, validate_dt
from ..task import columns, setpoint_moved

# ---------------------------------------------------------------------------
# Homing
# ---------------------------------------------------------------------------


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
