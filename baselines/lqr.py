"""LQR and LQR with integral action (LQI) on the nominal model.

State ``x = [psi - r, psi']`` (rad, rad/s), from the encoder error and the gyro.  LQI
augments it with ``z = int (psi - r) dt`` to remove the steady-state error that
friction leaves.  Gains come from ``control.lqr`` on :func:`halfquad_gym.model.state_space`.

With a rotor lag (``thrust_lag > 0``, an Aero 2) the model has a third state, the lagged
drive ``v`` (V) that the thrust follows, and every design here includes it:
``x = [psi - r, psi', v]`` for LQR and ``[z, psi - r, psi', v]`` for LQI.  The drive is
not measured; the controller estimates it from the commands it has sent (the
observation's ``prev_action``, a known input), through the lag of the nominal model
discretised with zero-order hold (:class:`DriveEstimate`).  Without lag nothing changes:
the designs, the gains and the controllers' states are those of the guide's model.

Default weights, found by a seeded random search over the benchmark protocol on the
``ideal`` and ``lab`` profiles (the design itself uses only the nominal model):

* LQR: ``Q = diag(250, 6)``, ``R = 0.2``: meets every spec on ``ideal``.
* LQI: ``Q = diag(2, 236, 2.3)`` over ``[z, psi - r, psi']``, ``R = 0.063``, with the
  integrator active within 0.9 deg of the setpoint: every spec on every test on
  ``ideal`` and ``lab`` (with and without the Kalman observer).  A wider band lets the integrator
  creep the yaw through the static friction long after the step, which moves the
  response's peak (and so t_p) to the end of the record.

With the lag the defaults are :data:`LAG_LQR_Q`, :data:`LAG_LQI_Q` and :data:`LAG_LQ_R`
(weights over the longer states, the drive unweighted), chosen by
``benchmarks/tune_lag_weights.py`` on the validation plants of ``aero2-randomized``
(:func:`halfquad_gym.benchmark.run_validation`), never on the scored protocol.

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

__all__ = [
    "LQRDesign",
    "design_lqr",
    "design_lqi",
    "lqi_system",
    "default_weights",
    "check_weights",
    "DriveEstimate",
    "LQRController",
    "LQIController",
    "LQR_Q",
    "LQR_R",
    "LQI_Q",
    "LQ_R",
    "LAG_LQR_Q",
    "LAG_LQR_R",
    "LAG_LQI_Q",
    "LAG_LQ_R",
]

LQR_Q = (250.0, 6.0)
LQR_R = 0.2
LQI_Q = (2.0, 236.0, 2.3)
LQ_R = 0.063
#: defaults with a rotor lag: over ``[psi - r, psi', v]`` (LQR) and ``[z, psi - r, psi', v]`` (LQI)
LAG_LQR_Q = (258.0, 1.13, 0.0)
LAG_LQR_R = 0.0471
LAG_LQI_Q = (0.521, 1100.0, 3.8, 0.0)
LAG_LQ_R = 0.272
#: the integrator runs only within this error band, rad (integral separation)
INTEGRAL_BAND = math.radians(0.9)


class LQRDesign(NamedTuple):
    """Gain ``K`` (``u = -K x``), closed-loop poles, and the weights used."""

    K: np.ndarray
    poles: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    integral: bool
    #: the nominal plant the gain was designed on (its lag decides the states)
    params: AeroParams = AeroParams()

    @property
    def lag(self) -> bool:
        """True when the states include the lagged drive ``v`` (the last gain)."""
        return model.has_lag(self.params)


def default_weights(params: AeroParams | None, integral: bool) -> tuple[tuple[float, ...], float]:
    """The default ``(Q, R)`` of LQR (``integral=False``) or LQI on ``params``: with or without its lag."""
    lag = model.has_lag(params)
    if integral:
        return (LAG_LQI_Q, LAG_LQ_R) if lag else (LQI_Q, LQ_R)
    return (LAG_LQR_Q, LAG_LQR_R) if lag else (LQR_Q, LQR_R)


def check_weights(Q: Any, R: Any, n: int, lag: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``Q`` (``n`` diagonal weights or an ``n x n`` matrix) and ``R`` (a scalar) as matrices, checked; ``lag``: the
    states include the lagged drive (the error says so)."""
    Qm = np.diag(np.asarray(Q, dtype=float)) if np.ndim(Q) == 1 else np.asarray(Q, dtype=float)
    Rm = np.atleast_2d(np.asarray(R, dtype=float))
    if Qm.shape != (n, n) or Rm.shape != (1, 1):
        raise ValueError(
            f"Q must be {n} weights or an {n}x{n} matrix and R a scalar; got {Qm.shape}, {Rm.shape}"
            + (" (this plant has a rotor lag, so its states include the lagged drive)" if lag else "")
        )
    if np.any(np.linalg.eigvalsh((Qm + Qm.T) / 2) < 0) or Rm[0, 0] <= 0:
        raise ValueError("Q must be positive semidefinite and R positive")
    return Qm, Rm


def design_lqr(params: AeroParams | None = None, Q: Any = None, R: Any = None) -> LQRDesign:
    """LQR gain on ``x = [psi - r, psi']`` (and the drive ``v`` with a lag) with ``control.lqr``.

    Parameters
    ----------
    params : AeroParams, optional
        Nominal plant.
    Q : sequence of floats or square array, optional
        State weights: 2 (3 with a rotor lag); :func:`default_weights` if omitted.
    R : float, optional
        Input weight, 1/V^2.

    Returns
    -------
    LQRDesign
    """
    p = params if params is not None else AeroParams()
    q0, r0 = default_weights(p, integral=False)
    sys = model.state_space(p)
    Qm, Rm = check_weights(q0 if Q is None else Q, r0 if R is None else R, sys.nstates, model.has_lag(p))
    K, _, E = control.lqr(sys.A, sys.B, Qm, Rm)
    return LQRDesign(np.asarray(K).reshape(-1), np.asarray(E), Qm, Rm, False, p)


def lqi_system(params: AeroParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Augmented ``(A, B)`` over ``[z, psi - r, psi']`` (and ``v`` with a lag) with ``z' = psi - r``."""
    sys = model.state_space(params)
    n = sys.nstates + 1
    A = np.zeros((n, n))
    A[0, 1] = 1.0
    A[1:, 1:] = sys.A
    B = np.vstack([[0.0], sys.B])
    return A, B


def design_lqi(params: AeroParams | None = None, Q: Any = None, R: Any = None) -> LQRDesign:
    """LQI gain on ``[z, psi - r, psi']`` (and ``v`` with a lag; integral action) with ``control.lqr``.

    ``Q`` has 3 weights (4 with a rotor lag); :func:`default_weights` where omitted.
    """
    p = params if params is not None else AeroParams()
    q0, r0 = default_weights(p, integral=True)
    A, B = lqi_system(p)
    Qm, Rm = check_weights(q0 if Q is None else Q, r0 if R is None else R, A.shape[0], model.has_lag(p))
    K, _, E = control.lqr(A, B, Qm, Rm)
    return LQRDesign(np.asarray(K).reshape(-1), np.asarray(E), Qm, Rm, True, p)


class DriveEstimate:
    """The lagged drive ``v`` from the commands sent, through the nominal lag (ZOH, exact).

    ``v[k] = a v[k-1] + b u[k-1]`` with ``a`` and ``b`` the drive's row of the nominal
    model discretised by ``control.c2d`` at the control period; ``v`` is 0 at an episode
    start (the plant starts at rest).  The command ``u[k-1]`` is the observation's
    ``prev_action`` times the voltage limit.
    """

    def __init__(self, params: AeroParams, dt: float) -> None:
        if not model.has_lag(params):
            raise ValueError("DriveEstimate needs a plant with a rotor lag (thrust_lag > 0)")
        d = control.c2d(model.state_space(params), dt, method="zoh")
        self.a = float(d.A[2, 2])
        self.b = float(d.B[2, 0])

    def update(self, v: np.ndarray, u_prev: np.ndarray, start: np.ndarray) -> np.ndarray:
        """This period's drive from last period's estimate and command (V), 0 where an episode starts."""
        return np.where(start, 0.0, self.a * v + self.b * u_prev)


class LQRController:
    """``u = -K [psi - r, psi'] = K0 e - K1 gyro``, saturated (``- K2 v`` with a rotor lag).

    Stateless without lag.  With a lag, ``state`` is an ``(n, 1)`` array of the drive
    estimate ``[v]`` (:class:`DriveEstimate`), and ``dt`` is required.
    """

    def __init__(self, design: LQRDesign, params: AeroParams | None = None, dt: float | None = None) -> None:
        if design.integral:
            raise ValueError("LQRController needs a design from design_lqr (use LQIController for LQI)")
        self.K = design.K.copy()
        self.voltage_limit = (params or AeroParams()).voltage_limit
        self.drive = _drive(design, dt)

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3 predictor protocol; stateless without a lag, ``state`` = ``[v]`` with one."""
        if self.drive is None:
            o, single = as_batch(obs)
            u = self.K[0] * o[:, OBS["error"]] - self.K[1] * o[:, OBS["gyro_rate"]]
            return to_action(u, self.voltage_limit, single), state
        o, single, start, st = stateful_inputs(obs, state, episode_start, 1)
        v = self.drive.update(st[:, 0], o[:, OBS["prev_action"]] * self.voltage_limit, start)
        u = self.K[0] * o[:, OBS["error"]] - self.K[1] * o[:, OBS["gyro_rate"]] - self.K[2] * v
        return to_action(u, self.voltage_limit, single), v[:, None]


def _drive(design: LQRDesign, dt: float | None) -> DriveEstimate | None:
    if not design.lag:
        return None
    if dt is None or not dt > 0:
        raise ValueError(f"a design with a rotor lag needs the control period dt > 0 (s), got {dt!r}")
    return DriveEstimate(design.params, dt)


class LQIController:
    """LQI with anti-windup, as a stateful SB3-style policy.

    ``u = -Kz z + Kp e - Kd gyro`` with ``z[k] = z[k-1] - e[k] dt`` (``z`` integrates
    ``psi - r``).  Anti-windup by conditional integration: the integrator runs only
    within ``band`` of the setpoint (integral separation, 0.9 deg by default), and holds
    while the unsaturated command is beyond the voltage limit and the integrator would
    drive it further.  ``z`` restarts at 0 at every episode start and every new setpoint.

    ``state`` is an ``(n, 1)`` array of ``[z]`` per environment.  With a rotor lag the law
    adds ``- Kv v`` and ``state`` is ``(n, 2)``: ``[z, v]``, ``v`` the drive estimate of
    :class:`DriveEstimate` (which a new setpoint does not reset: it is the rotors' state).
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
        self.drive = _drive(design, dt)

    @property
    def width(self) -> int:
        """Entries of ``state`` per environment: ``[z]``, or ``[z, v]`` with a lag."""
        return 1 if self.drive is None else 2

    def integrate(
        self, z: np.ndarray, e: np.ndarray, gyro: np.ndarray, new_setpoint: np.ndarray, v: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One integrator update and the command; arrays of length n (``v``, the drive, with a lag)."""
        z = np.where(new_setpoint, 0.0, z)
        Kz, Kp, Kd = self.K[:3]
        drag = 0.0 if v is None else self.K[3] * v  # subtracting 0.0 is exact: without lag, the guide-model law
        z_try = np.where(np.abs(e) <= self.band, z - e * self.dt, z)
        u_try = -Kz * z_try + Kp * e - Kd * gyro - drag
        winding = (np.abs(u_try) > self.voltage_limit) & (np.sign(u_try) == np.sign(-Kz * (z_try - z)))
        z = np.where(winding, z, z_try)
        return z, -Kz * z + Kp * e - Kd * gyro - drag

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol with ``state`` = ``[z]`` (``[z, v]`` with a lag) per env."""
        o, single, start, st = stateful_inputs(obs, state, episode_start, self.width)
        v = None
        if self.drive is not None:
            v = self.drive.update(st[:, 1], o[:, OBS["prev_action"]] * self.voltage_limit, start)
        z, u = self.integrate(st[:, 0], o[:, OBS["error"]], o[:, OBS["gyro_rate"]], new_setpoint(o, start), v)
        return to_action(u, self.voltage_limit, single), (z[:, None] if v is None else np.column_stack([z, v]))
