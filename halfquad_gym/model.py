"""The lab guide's linear model as python-control objects, for controller design.

Controllers are designed on this nominal model (lab guide, section 2), never on
the true, possibly randomized plant of :mod:`halfquad_gym.dynamics`.

python-control is imported on the first call, so ``import halfquad_gym`` and
``gym.make`` stay fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .params import AeroParams

if TYPE_CHECKING:
    import control

__all__ = ["transfer_function", "state_space", "has_lag", "steady_state_gain", "time_constant"]


def _params(params: AeroParams | None) -> AeroParams:
    if params is None:
        return AeroParams()
    if not isinstance(params, AeroParams):
        raise TypeError(f"params must be an AeroParams or None, got {type(params).__name__}")
    return params


def has_lag(params: AeroParams | None = None) -> bool:
    """True when the plant's thrust lags its voltage (``thrust_lag > 0``): the model then has a third state."""
    return _params(params).thrust_lag > 0.0


def transfer_function(params: AeroParams | None = None) -> control.TransferFunction:
    """Yaw transfer function ``Psi(s)/U(s) = -2 Kyp / (Jy s^2 + Dy s)`` (guide eq. 2.4), with the rotor lag.

    With ``thrust_lag = T > 0`` (an Aero 2's rotors, about 0.16 s) the thrust follows the
    voltage through ``1 / (T s + 1)``, so ``Psi(s)/U(s) = -2 Kyp / ((Jy s^2 + Dy s)(T s + 1))``.
    With ``T = 0`` it is exactly the guide's model.

    Parameters
    ----------
    params : AeroParams, optional
        Plant constants; the Aero's defaults if omitted.

    Returns
    -------
    control.TransferFunction
        From voltage ``u`` (V) to yaw ``psi`` (rad).
    """
    import control

    p = _params(params)
    den = np.array([p.Jy, p.Dy, 0.0])
    if has_lag(p):
        den = np.polymul(den, [p.thrust_lag, 1.0])
    return control.tf([-2.0 * p.Kyp], den, inputs="u", outputs="psi")


def state_space(params: AeroParams | None = None) -> control.StateSpace:
    """State-space model with ``x = [psi, psi']`` (rad, rad/s), input ``u`` (V), output ``psi``.

    Without lag, ``A = [[0, 1], [0, -Dy/Jy]]``, ``B = [[0], [-2 Kyp / Jy]]``, ``C = [1, 0]``,
    ``D = 0``.  With ``thrust_lag = T > 0`` a third state ``v``, the lagged drive (V) that
    the thrust follows, joins: ``x = [psi, psi', v]`` with ``v' = (u - v) / T`` and
    ``psi'' = (-Dy psi' - 2 Kyp v) / Jy``, as in :mod:`halfquad_gym.dynamics`.  ``params``
    as for :func:`transfer_function`.

    Returns
    -------
    control.StateSpace
        Realisation of the same transfer function, states named ``psi``, ``psi_dot``
        (and ``drive`` with lag).
    """
    import control

    p = _params(params)
    if not has_lag(p):
        A = np.array([[0.0, 1.0], [0.0, -p.Dy / p.Jy]])
        B = np.array([[0.0], [-2.0 * p.Kyp / p.Jy]])
        return control.ss(A, B, [[1.0, 0.0]], [[0.0]], inputs="u", outputs="psi", states=["psi", "psi_dot"])
    lam = 1.0 / p.thrust_lag
    A = np.array([[0.0, 1.0, 0.0], [0.0, -p.Dy / p.Jy, -2.0 * p.Kyp / p.Jy], [0.0, 0.0, -lam]])
    B = np.array([[0.0], [0.0], [lam]])
    return control.ss(A, B, [[1.0, 0.0, 0.0]], [[0.0]], inputs="u", outputs="psi", states=["psi", "psi_dot", "drive"])


def steady_state_gain(params: AeroParams | None = None) -> float:
    """The guide's ``K = -2 Kyp / Dy``, rad/(V s)."""
    return _params(params).K


def time_constant(params: AeroParams | None = None) -> float:
    """The guide's ``tau = Jy / Dy``, s."""
    return _params(params).tau
