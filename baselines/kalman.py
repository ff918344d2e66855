"""A Kalman observer fusing the encoder and the gyro, feeding LQI (lab guide, section 1).

The filter runs on the nominal model discretised with zero-order hold, with the state
``[psi, psi', b]`` (``b`` the gyro bias), the applied voltage as input, and the
measurements ``y = [psi_enc, gyro] = [psi, psi' + b] + noise``.  With a rotor lag
(``thrust_lag > 0``) the model's lagged drive joins the state, ``[psi, psi', v, b]``: the
filter estimates it from the commands sent (a known input) and the measurements, and
the LQI law of the lag-aware design uses it.

Noise covariances come from the sensor parameters: the encoder's quantisation
(``q^2 / 12``) and the gyro's white noise; process noise is the unmodelled friction
torque on the rate and a slow random walk of the bias.  The steady-state gain solves the
discrete Riccati equation (``scipy.linalg.solve_discrete_are``); ``control.dlqe``
gives the same filter in predictor form (tested).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import control
import numpy as np
import scipy.linalg

from halfquad_gym import model
from halfquad_gym.params import AeroParams, get_profile, validate_dt

from .common import OBS, new_setpoint, stateful_inputs, to_action
from .lqr import LQIController, LQRDesign

__all__ = ["KalmanDesign", "design_kalman", "KalmanLQI"]

#: process noise: rate disturbance, rad/s^2 (about the lab friction / Jy), and bias walk, rad/s per sqrt(s)
RATE_DISTURBANCE = 0.5
BIAS_WALK = 1e-3


class KalmanDesign(NamedTuple):
    """Discrete model and steady-state gains of the observer."""

    A: np.ndarray  #: 3x3 state transition over one period (4x4 with a rotor lag)
    B: np.ndarray  #: 3x1 input matrix, per V
    C: np.ndarray  #: 2x3 measurement matrix
    M: np.ndarray  #: 3x2 measurement-update gain (current estimator)
    P: np.ndarray  #: steady-state a priori error covariance
    Q: np.ndarray
    R: np.ndarray
    dt: float


def design_kalman(
    dt: float = 0.02, params: AeroParams | None = None, sensors: AeroParams | None = None
) -> KalmanDesign:
    """Steady-state Kalman filter for ``[psi, psi', bias]``.

    Parameters
    ----------
    dt : float
        Control period, s.
    params : AeroParams, optional
        Nominal plant (``Jy``, ``Dy``, ``Kyp``); the Aero's defaults if omitted.
    sensors : AeroParams, optional
        Where the noise levels come from; the ``lab`` profile's sensors if omitted.  The rate's is
        the gyro's white noise, or, with ``velocity_window > 0``, the encoder velocity's rounding
        (two counts' over the window: variance ``q^2 / 6 / window^2``).

    Returns
    -------
    KalmanDesign
    """
    dt = validate_dt(dt)
    p = params if params is not None else AeroParams()
    s = sensors if sensors is not None else get_profile("lab").nominal
    d = control.c2d(model.state_space(p), dt, method="zoh")
    m = d.nstates  # plant states: [psi, psi'] or [psi, psi', v]
    A = np.eye(m + 1)
    A[:m, :m] = d.A
    B = np.zeros((m + 1, 1))
    B[:m, 0] = d.B[:, 0]
    C = np.zeros((2, m + 1))
    C[0, 0] = C[1, 1] = C[1, m] = 1.0
    q = s.encoder_resolution
    # the rate's noise: the gyro's, or an encoder velocity's, the difference of two counts' rounding over its window
    rate_var = 2.0 * q * q / 12.0 / s.velocity_window**2 if s.velocity_window > 0.0 else s.gyro_noise_std**2
    R = np.diag([max(q * q / 12.0, 1e-12), max(rate_var, 1e-12)])
    Q = np.diag([1e-12, (RATE_DISTURBANCE * dt) ** 2, *([1e-12] * (m - 2)), BIAS_WALK**2 * dt])
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return KalmanDesign(A, B, C, M, P, Q, R, dt)


class KalmanLQI:
    """Observer-based LQI: the Kalman estimate of ``[psi, psi']`` feeds the LQI law.

    A stateful SB3-style policy; ``state`` is an ``(n, 5)`` array per environment of
    ``[psi_hat, rate_hat, bias_hat, z, r]``, in a frame that puts the episode's first
    setpoint at 0: the observation holds no absolute angle, so ``r`` sums the
    ``reference_step`` entries and the measured yaw is ``r - error``.  At an episode
    start the plant is at rest, so the estimate starts at the encoder angle, zero rate,
    and the gyro reading as the bias.  With a rotor lag the state is ``(n, 6)``,
    ``[psi_hat, rate_hat, v_hat, bias_hat, z, r]``, the drive starting at 0, and the law
    is the lag-aware LQI (its design and the filter's must agree on the lag).
    """

    def __init__(self, lqi: LQRDesign, kf: KalmanDesign, params: AeroParams | None = None) -> None:
        self.law = LQIController(lqi, kf.dt, params)
        self.kf = kf
        self.voltage_limit = self.law.voltage_limit
        self.m = kf.A.shape[0]  # observer states, the bias last
        if (self.m == 4) != lqi.lag:
            raise ValueError(
                "the LQI design and the Kalman filter must both have the rotor lag or both not: "
                f"the filter has {self.m} states, the LQI {len(lqi.K)} gains"
            )

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol with the observer and integrator in ``state``."""
        m = self.m
        o, single, start, st = stateful_inputs(obs, state, episode_start, m + 2)
        n = o.shape[0]
        r = np.where(start, 0.0, st[:, m + 1] + o[:, OBS["reference_step"]])
        y = np.stack([r - o[:, OBS["error"]], o[:, OBS["gyro_rate"]]], axis=1)
        u_prev = o[:, OBS["prev_action"]] * self.voltage_limit
        x = st[:, :m] @ self.kf.A.T + u_prev[:, None] * self.kf.B[:, 0]
        x = x + (y - x @ self.kf.C.T) @ self.kf.M.T
        x0 = np.column_stack([y[:, 0], *([np.zeros(n)] * (m - 2)), y[:, 1]])
        x = np.where(start[:, None], x0, x)
        v = x[:, 2] if m == 4 else None
        z, u = self.law.integrate(st[:, m], r - x[:, 0], x[:, 1], new_setpoint(o, start), v)
        return to_action(u, self.voltage_limit, single), np.column_stack([x, z, r])
