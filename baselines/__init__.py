"""Classical baselines for the half-quadrotor, each a design function plus a controller.

Every controller follows Stable-Baselines3's predictor protocol,
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``,
reads only the environment's observation (the encoder's tracking error, the gyro rate, the
setpoint's change over the last period, the previous action and the error's integral) and
is designed on the nominal model of :mod:`halfquad_gym.model`, with the rotor lag where
the plant has one.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from halfquad_gym.params import AeroParams

if TYPE_CHECKING:
    from .kalman import KalmanLQI, design_kalman
    from .lqr import LQIController, LQRController, design_lqi, design_lqr
    from .mpc import MPCController, design_mpc
    from .pd import PDController, design_pd

    Baseline = PDController | LQRController | LQIController | KalmanLQI | MPCController

__all__ = [
    "Baseline",
    "BaselineEntry",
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

#: the module of each design function and controller.  They load on first use, so reading
#: :data:`BASELINES` (the command line's help) does not import python-control.
_HOMES = {
    "design_pd": "pd",
    "PDController": "pd",
    "design_lqr": "lqr",
    "design_lqi": "lqr",
    "LQRController": "lqr",
    "LQIController": "lqr",
    "design_kalman": "kalman",
    "KalmanLQI": "kalman",
    "design_mpc": "mpc",
    "MPCController": "mpc",
}


def __getattr__(name: str) -> Any:
    if name == "Baseline":
        value: Any = (
            __getattr__("PDController")
            | __getattr__("LQRController")
            | __getattr__("LQIController")
            | __getattr__("KalmanLQI")
            | __getattr__("MPCController")
        )
    elif name in _HOMES:
        value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


@dataclass(frozen=True)
class BaselineEntry:
    """One classical baseline: how to build it, and what the command line says of it.

    Calling the entry builds the controller: ``BASELINES["lqi"](dt, params)``.
    """

    #: factory(dt, nominal params)
    build: Callable[[float, AeroParams], Baseline]
    #: one phrase for ``--policy``'s help
    summary: str
    #: whether ``halfquad design NAME`` designs it and prints its gains
    designable: bool = True
    #: the optional dependency group (``pip install halfquad_gym[extra]``) it needs, if any
    extra: str | None = None

    def __call__(self, dt: float, params: AeroParams) -> Baseline:
        return self.build(dt, params)

    @property
    def help(self) -> str:
        """The summary, with the extra it needs."""
        return self.summary + (f"; needs the [{self.extra}] extra" if self.extra else "")


def _pd(dt: float, params: AeroParams) -> PDController:
    from .pd import PDController, design_pd

    d = design_pd(po=7.5, tp=1.25, params=params)
    return PDController(d.kp, d.kd, params)


def _lqr(dt: float, params: AeroParams) -> LQRController:
    from .lqr import LQRController, design_lqr

    return LQRController(design_lqr(params), params, dt)


def _lqi(dt: float, params: AeroParams) -> LQIController:
    from .lqr import LQIController, design_lqi

    return LQIController(design_lqi(params), dt, params)


def _kalman_lqi(dt: float, params: AeroParams) -> KalmanLQI:
    from .kalman import KalmanLQI, design_kalman
    from .lqr import design_lqi

    return KalmanLQI(design_lqi(params), design_kalman(dt, params), params)


def _mpc(dt: float, params: AeroParams) -> MPCController:
    from .mpc import MPCController, design_mpc

    return MPCController(design_mpc(dt, params), params)


#: name -> entry; the names accepted by ``halfquad eval --policy``, and (where designable) by ``halfquad design``.
BASELINES: dict[str, BaselineEntry] = {
    "pd": BaselineEntry(_pd, "the lab guide's PD, designed for 7.5 percent overshoot and a 1.25 s peak time"),
    "lqr": BaselineEntry(_lqr, "LQR on the tracking error and rate, with the rotor's drive where it lags"),
    "lqi": BaselineEntry(_lqi, "LQR with integral action"),
    "kalman-lqi": BaselineEntry(_kalman_lqi, "LQI on a Kalman observer of encoder and gyro", designable=False),
    "mpc": BaselineEntry(_mpc, "linear MPC with integral action and a hard voltage bound", extra="mpc"),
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
