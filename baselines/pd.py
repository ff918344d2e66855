"""PD control designed from overshoot and peak-time specs (lab guide, section 3).

``u = kp (r - psi) - kd psi'``, with ``psi`` from the encoder and ``psi'`` from the gyro,
exactly as ``half_quad_pd_design.m``:

    zeta = -log(PO/100) / sqrt(log(PO/100)^2 + pi^2)
    wn   = pi / (tp sqrt(1 - zeta^2))
    kp   = -Jy wn^2 / (2 Kyp)
    kd   = -(2 Jy zeta wn - Dy) / (2 Kyp)
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from halfquad_gym.params import AeroParams

from .common import OBS, as_batch, to_action

__all__ = ["PDDesign", "design_pd", "PDController"]


class PDDesign(NamedTuple):
    """Result of :func:`design_pd`."""

    kp: float  #: proportional gain, V/rad
    kd: float  #: derivative gain, V s/rad
    zeta: float  #: damping ratio
    wn: float  #: natural frequency, rad/s
    po: float  #: overshoot spec, %
    tp: float  #: peak-time spec, s


def design_pd(po: float = 7.5, tp: float = 1.25, params: AeroParams | None = None) -> PDDesign:
    """PD gains from percent overshoot and peak time (guide eq. 3.2-3.3).

    Parameters
    ----------
    po : float
        Percent overshoot, in (0, 100).
    tp : float
        Peak time, s, > 0.
    params : AeroParams, optional
        Nominal plant; the Aero's defaults if omitted.

    Returns
    -------
    PDDesign
        With the defaults, kp = 43.2128 V/rad and kd = 12.8045 V s/rad.
    """
    if not (isinstance(po, (int, float)) and 0.0 < po < 100.0):
        raise ValueError(f"po must be a percent overshoot in (0, 100), got {po!r}")
    if not (isinstance(tp, (int, float)) and 0.0 < tp < math.inf):
        raise ValueError(f"tp must be a positive peak time in s, got {tp!r}")
    p = params if params is not None else AeroParams()
    lg = math.log(po / 100.0)
    zeta = -lg * math.sqrt(1.0 / (lg**2 + math.pi**2))
    wn = math.pi / (tp * math.sqrt(1.0 - zeta**2))
    kp = -p.Jy * wn**2 / (2.0 * p.Kyp)
    kd = -(2.0 * p.Jy * zeta * wn - p.Dy) / (2.0 * p.Kyp)
    return PDDesign(kp, kd, zeta, wn, float(po), float(tp))


class PDController:
    """The guide's PD law as a policy: ``u = kp e - kd gyro``, saturated at the voltage limit.

    Parameters
    ----------
    kp, kd : float
        Gains, V/rad and V s/rad.
    params : AeroParams, optional
        Supplies the voltage limit used to normalise the action.
    """

    def __init__(self, kp: float, kd: float, params: AeroParams | None = None) -> None:
        if not (math.isfinite(kp) and math.isfinite(kd)):
            raise ValueError(f"kp and kd must be finite, got {kp!r}, {kd!r}")
        self.kp, self.kd = float(kp), float(kd)
        self.voltage_limit = (params or AeroParams()).voltage_limit

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3 predictor protocol; stateless (returns ``state`` unchanged)."""
        o, single = as_batch(obs)
        u = self.kp * o[:, OBS["error"]] - self.kd * o[:, OBS["gyro_rate"]]
        return to_action(u, self.voltage_limit, single), state

    def __repr__(self) -> str:
        return f"PDController(kp={self.kp:.4f}, kd={self.kd:.4f})"
