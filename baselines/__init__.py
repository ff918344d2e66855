"""Classical baselines for the half-quadrotor, each a design function plus a controller.

Every controller follows Stable-Baselines3's predictor protocol,
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``,
reads only the environment's observation (the encoder's tracking error, the gyro rate, the
setpoint's change over the last period, the previous action and the error's integral) and
is designed on the nominal model of :mod:`halfquad_gym.model`, with the rotor lag where
the plant has one.
"""

from __future__ import annotations

from collections.abc import Callable

from halfquad_gym.params import AeroParams

from .kalman import KalmanLQI, design_kalman
from .lqr import LQIController, LQRController, design_lqi, design_lqr
from .mpc import MPCController, design_mpc
from .pd import PDController, design_pd

__all__ = [
    "Baseline",
    "BASELINES",
    "make_baseline",
    "design_pd",
    "PDController",
    "design_lqr",
    "design_lqi",
    "LQRController",
    "LQIController",
    "design_kalman",
    "KalmanLQI",
    "design_mpc",
    "MPCController",
]


def _pd(dt: float, params: AeroParams) -> PDController:
    d = design_pd(po=7.5, tp=1.25, params=params)
    return PDController(d.kp, d.kd, params)


def _lqr(dt: float, params: AeroParams) -> LQRController:
    return LQRController(design_lqr(params), params, dt)


def _lqi(dt: float, params: AeroParams) -> LQIController:
    return LQIController(design_lqi(params), dt, params)


def _kalman_lqi(dt: float, params: AeroParams) -> KalmanLQI:
    return KalmanLQI(design_lqi(params), design_kalman(dt, params), params)


def _mpc(dt: float, params: AeroParams) -> MPCController:
    return MPCController(design_mpc(dt, params), params)


Baseline = PDController | LQRController | LQIController | KalmanLQI | MPCController

#: name -> factory(dt, nominal params); the names accepted by ``halfquad eval --policy``.
BASELINES: dict[str, Callable[[float, AeroParams], Baseline]] = {
    "pd": _pd,
    "lqr": _lqr,
    "lqi": _lqi,
    "kalman-lqi": _kalman_lqi,
    "mpc": _mpc,
}


def make_baseline(name: str, dt: float = 0.02, params: AeroParams | None = None) -> Baseline:
    """A ready baseline controller by name (``pd``, ``lqr``, ``lqi``, ``kalman-lqi``, ``mpc``; MPC needs the
    ``[mpc]`` extra, OSQP).

    Every one is a policy with SB3's ``predict``, on a batch of observations:

    >>> import numpy as np
    >>> action, state = make_baseline("lqi").predict(np.zeros((2, 5), dtype=np.float32))
    >>> action.shape
    (2, 1)
    """
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; valid names: {sorted(BASELINES)}")
    return BASELINES[name](dt, params if params is not None else AeroParams())
