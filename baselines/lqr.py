"""LQR and LQR with integral action (LQI) on the nominal model.

State ``x = [psi - r, psi']`` (rad, rad/s), from the encoder error and the gyro.  LQI
augments it with ``z = int (psi - r) dt`` to remove the steady-state error that
friction leaves.  Gains come from ``control.lqr`` on :func:`halfquad_gym.model.state_space`.

Default weights, found by a seeded random search over the benchmark protocol on the
``ideal`` and ``lab`` profiles (the design itself uses only the nominal model):

* LQR: ``Q = diag(250, 6)``, ``R = 0.2``: meets every spec on ``ideal``.
* LQI: ``Q = diag(2, 236, 2.3)`` over ``[z, psi - r, psi']``, ``R = 0.063``, with the
  integrator active within 0.9 deg of the setpoint: every spec on every test on
  ``ideal`` and ``lab`` (with and without the Kalman observer).  A wider band lets the integrator
  creep the yaw through the static friction long after the step, which moves the
  response's peak (and so t_p) to the end of the record.

For comparison, Quanser's 2-DOF courseware used ``Q = diag(200, 75, 0, 0)`` and
``R = 0.005 I`` over [pitch, yaw, rates] without integral action.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import control
import numpy as np

from halfquad_gym import model
from halfquad_gym.params import AeroParams

from .common import OBS, as_batch, new_setpoint, stateful_inputs, to_action

__all__ = ["LQRDesign", "design_lqr", "design_lqi", "LQRController", "LQIController", "LQR_Q", "LQR_R", "LQI_Q", "LQ_R"]

LQR_Q = (250.0, 6.0)
LQR_R = 0.2
LQI_Q = (2.0, 236.0, 2.3)
LQ_R = 0.063
#: the integrator runs only within this error band, rad (integral separation)
INTEGRAL_BAND = math.radians(0.9)


class LQRDesign(NamedTuple):
    """Gain ``K`` (``u = -K x``), closed-loop poles, and the weights used."""

    K: np.ndarray
    poles: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    integral: bool


def _weights(Q: Any, R: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    Qm = np.diag(np.asarray(Q, dtype=float)) if np.ndim(Q) == 1 else np.asarray(Q, dtype=float)
    Rm = np.atleast_2d(np.asarray(R, dtype=float))
    if Qm.shape != (n, n) or Rm.shape != (1, 1):
        raise ValueError(f"Q must be {n} weights or an {n}x{n} matrix and R a scalar; got {Qm.shape}, {Rm.shape}")
    if np.any(np.linalg.eigvalsh((Qm + Qm.T) / 2) < 0) or Rm[0, 0] <= 0:
        raise ValueError("Q must be positive semidefinite and R positive")
    return Qm, Rm


def design_lqr(params: AeroParams | None = None, Q: Any = LQR_Q, R: Any = LQR_R) -> LQRDesign:
    """LQR gain on ``x = [psi - r, psi']`` with ``control.lqr``.

    Parameters
    ----------
    params : AeroParams, optional
        Nominal plant.
    Q : sequence of 2 floats or 2x2 array
        State weights.
    R : float
        Input weight, 1/V^2.

    Returns
    -------
    LQRDesign
    """
    sys = model.state_space(params)
    Qm, Rm = _weights(Q, R, 2)
    K, _, E = control.lqr(sys.A, sys.B, Qm, Rm)
    return LQRDesign(np.asarray(K).reshape(-1), np.asarray(E), Qm, Rm, False)


def lqi_system(params: AeroParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Augmented ``(A, B)`` over ``[z, psi - r, psi']`` with ``z' = psi - r``."""
    sys = model.state_space(params)
    A = np.zeros((3, 3))
    A[0, 1] = 1.0
    A[1:, 1:] = sys.A
    B = np.vstack([[0.0], sys.B])
    return A, B


def design_lqi(params: AeroParams | None = None, Q: Any = LQI_Q, R: Any = LQ_R) -> LQRDesign:
    """LQI gain on ``[z, psi - r, psi']`` (integral action) with ``control.lqr``."""
    A, B = lqi_system(params)
    Qm, Rm = _weights(Q, R, 3)
    K, _, E = control.lqr(A, B, Qm, Rm)
    return LQRDesign(np.asarray(K).reshape(-1), np.asarray(E), Qm, Rm, True)


class LQRController:
    """``u = -K [psi - r, psi'] = K0 e - K1 gyro``, saturated."""

    def __init__(self, design: LQRDesign, params: AeroParams | None = None) -> None:
        if design.integral:
            raise ValueError("LQRController needs a design from design_lqr (use LQIController for LQI)")
        self.K = design.K.copy()
        self.voltage_limit = (params or AeroParams()).voltage_limit

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3 predictor protocol; stateless."""
        o, single = as_batch(obs)
        u = self.K[0] * o[:, OBS["error"]] - self.K[1] * o[:, OBS["gyro_rate"]]
        return to_action(u, self.voltage_limit, single), state


class LQIController:
    """LQI with anti-windup, as a stateful SB3-style policy.

    ``u = -Kz z + Kp e - Kd gyro`` with ``z[k] = z[k-1] - e[k] dt`` (``z`` integrates
    ``psi - r``).  Anti-windup by conditional integration: the integrator runs only
    within ``band`` of the setpoint (integral separation, 0.9 deg by default), and holds
    while the unsaturated command is beyond the voltage limit and the integrator would
    drive it further.  ``z`` restarts at 0 at every episode start and every new setpoint.

    ``state`` is an ``(n, 1)`` array of ``[z]`` per environment.
    """

    def __init__(
        self, design: LQRDesign, dt: float, params: AeroParams | None = None, band: float = INTEGRAL_BAND
    ) -> None:
        if not design.integral:
            raise ValueError("LQIController needs a design from design_lqi")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        if not band > 0:
            raise ValueError(f"band must be a positive angle in rad, got {band!r}")
        self.K = design.K.copy()
        self.dt = float(dt)
        self.band = float(band)
        self.voltage_limit = (params or AeroParams()).voltage_limit

    def integrate(
        self, z: np.ndarray, e: np.ndarray, gyro: np.ndarray, new_setpoint: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """One integrator update and the command; arrays of length n."""
        z = np.where(new_setpoint, 0.0, z)
        Kz, Kp, Kd = self.K
        z_try = np.where(np.abs(e) <= self.band, z - e * self.dt, z)
        u_try = -Kz * z_try + Kp * e - Kd * gyro
        winding = (np.abs(u_try) > self.voltage_limit) & (np.sign(u_try) == np.sign(-Kz * (z_try - z)))
        z = np.where(winding, z, z_try)
        return z, -Kz * z + Kp * e - Kd * gyro

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol with ``state`` = ``[z]`` per env."""
        o, single, start, st = stateful_inputs(obs, state, episode_start, 1)
        z, u = self.integrate(st[:, 0], o[:, OBS["error"]], o[:, OBS["gyro_rate"]], new_setpoint(o, start))
        return to_action(u, self.voltage_limit, single), z[:, None]
