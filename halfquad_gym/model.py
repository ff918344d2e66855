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

__all__ = ["transfer_function", "state_space", "steady_state_gain", "time_constant"]


def _params(params: AeroParams | None) -> AeroParams:
    if params is None:
        return AeroParams()
    if not isinstance(params, AeroParams):
        raise TypeError(f"params must be an AeroParams or None, got {type(params).__name__}")
    return params


def transfer_function(params: AeroParams | None = None) -> control.TransferFunction:
    """Yaw transfer function ``Psi(s)/U(s) = -2 Kyp / (Jy s^2 + Dy s)`` (guide eq. 2.4).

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
    return control.tf([-2.0 * p.Kyp], [p.Jy, p.Dy, 0.0], inputs="u", outputs="psi")


def state_space(params: AeroParams | None = None) -> control.StateSpace:
    """State-space model with ``x = [psi, psi']`` (rad, rad/s), input ``u`` (V), output ``psi``.

    ``A = [[0, 1], [0, -Dy/Jy]]``, ``B = [[0], [-2 Kyp / Jy]]``, ``C = [1, 0]``, ``D = 0``;
    ``params`` as for :func:`transfer_function`.

    Returns
    -------
    control.StateSpace
        Realisation of the same transfer function, states named ``psi`` and ``psi_dot``.
    """
    import control

    p = _params(params)
    A = np.array([[0.0, 1.0], [0.0, -p.Dy / p.Jy]])
    B = np.array([[0.0], [-2.0 * p.Kyp / p.Jy]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    return control.ss(A, B, C, D, inputs="u", outputs="psi", states=["psi", "psi_dot"])


def steady_state_gain(params: AeroParams | None = None) -> float:
    """The guide's ``K = -2 Kyp / Dy``, rad/(V s)."""
    return _params(params).K


def time_constant(params: AeroParams | None = None) -> float:
    """The guide's ``tau = Jy / Dy``, s."""
    return _params(params).tau
