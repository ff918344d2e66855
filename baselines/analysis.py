"""What a design predicts on paper: loop margins and the linear step response, on the lag-aware model.

Every baseline here is a state feedback on the nominal model of
:func:`halfquad_gym.model.state_space` (with the rotor lag whenever ``thrust_lag > 0``):
PD is ``u = -[kp, kd] [psi - r, psi']``, LQR and LQI are their gains, and MPC's law
without an active bound is its discrete LQ gain.  Two things follow from the gain alone:

* :func:`loop_margins`: the loop broken at the plant input, ``L(s) = K (sI - A)^-1 B``,
  through python-control's ``stability_margins``: the gain margin, the phase margin and
  the delay margin (phase margin over the crossover frequency, the extra input delay the
  loop tolerates before it goes unstable).  A design on a model without the lag shows
  here how much of the Aero 2's 0.16 s it can take.
* :func:`step_prediction`: the closed loop's step response from the reference, linear and
  unsaturated, without friction, read by ``control.step_info`` (the metric semantics of
  :mod:`halfquad_gym.metrics`): PO and t_p as the model predicts them.

The guide's PD keeps the guide's formula (the lab's method); on an Aero 2 these figures
show on paper why it overshoots: the lag the formula does not see.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import control
import numpy as np

from halfquad_gym import model
from halfquad_gym.params import AeroParams

from .lqr import lqi_system

__all__ = ["LoopMargins", "loop_margins", "step_prediction", "StepPrediction", "pd_gain", "design_summary"]


#: a gain margin beyond this is the numerical trace of a phase that only tends to -180 deg
NO_PHASE_CROSSOVER = 1e6


class LoopMargins(NamedTuple):
    """Stability margins of the loop broken at the plant input."""

    gain_margin: float  #: factor by which the loop gain may grow (inf: never unstable)
    phase_margin_deg: float  #: deg
    delay_margin_s: float  #: extra input delay the loop tolerates, s (inf without a crossover)
    crossover_rad_s: float  #: gain crossover frequency, rad/s (nan without one)
    stable: bool  #: the nominal closed loop is stable


class StepPrediction(NamedTuple):
    """The linear closed loop's step response, as ``control.step_info`` reads it."""

    overshoot_pct: float
    peak_time_s: float


def pd_gain(kp: float, kd: float, params: AeroParams | None = None) -> np.ndarray:
    """PD as a state feedback over the model's states ``[psi, psi'(, v)]``: ``[kp, kd(, 0)]``."""
    return np.array([kp, kd, *([0.0] if model.has_lag(params) else [])])


def _system(params: AeroParams | None, integral: bool) -> tuple[np.ndarray, np.ndarray]:
    if integral:
        return lqi_system(params)
    sys = model.state_space(params)
    return np.asarray(sys.A), np.asarray(sys.B)


def _check_gain(K: Any, n: int) -> np.ndarray:
    k = np.asarray(K, dtype=float).reshape(-1)
    if k.size != n:
        raise ValueError(f"the gain must have {n} entries for this model's states, got {k.size}")
    return k


def loop_margins(
    K: Any, params: AeroParams | None = None, integral: bool = False, dt: float | None = None
) -> LoopMargins:
    """Gain, phase and delay margins of ``u = -K x`` on the nominal (lag-aware) model.

    Parameters
    ----------
    K : array
        State-feedback gain over ``[psi - r, psi'(, v)]``, or ``[z, psi - r, psi'(, v)]``
        with ``integral=True`` (the LQI states).
    params : AeroParams, optional
        Nominal plant; its ``thrust_lag`` decides whether the model has the drive state.
    integral : bool
        The gain includes the integrator state first.
    dt : float, optional
        For a discrete gain (MPC's): the model is discretised with zero-order hold at
        ``dt`` and the margins are those of the sampled loop.

    Returns
    -------
    LoopMargins
    """
    A, B = _system(params, integral)
    k = _check_gain(K, A.shape[0])
    if dt is None:
        L = control.ss(A, B, k[None, :], [[0.0]])
        stable = bool(np.all(np.linalg.eigvals(A - B @ k[None, :]).real < 0))
    else:
        d = control.c2d(control.ss(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], 1))), dt, method="zoh")
        L = control.ss(d.A, d.B, k[None, :], [[0.0]], dt)
        stable = bool(np.all(np.abs(np.linalg.eigvals(d.A - d.B @ k[None, :])) < 1))
    gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(L)
    gm, pm, wgc = float(gm), float(pm), float(wgc)
    if not gm < NO_PHASE_CROSSOVER:  # the phase only tends to -180 deg: no finite gain makes it unstable
        gm = math.inf
    delay = math.radians(pm) / wgc if math.isfinite(wgc) and wgc > 0 else math.inf
    return LoopMargins(gm, pm, delay, wgc if math.isfinite(wgc) else math.nan, stable)


def step_prediction(K: Any, params: AeroParams | None = None, integral: bool = False) -> StepPrediction:
    """The closed loop's step response from the reference on the nominal (lag-aware) model, linear.

    ``K`` and ``integral`` as for :func:`loop_margins`.  The reference enters where
    ``psi - r`` does: through the gain's error entry, and the integrator's ``z' = psi - r``.
    No saturation and no friction, so this is the design's promise, not the plant's answer.
    """
    A, B = _system(params, integral)
    n = A.shape[0]
    k = _check_gain(K, n)
    ie = 1 if integral else 0  # where psi (the error at r = 0) sits
    Br = B[:, 0] * k[ie]
    if integral:
        Br[0] -= 1.0
    C = np.zeros((1, n))
    C[0, ie] = 1.0
    info = control.step_info(control.ss(A - B @ k[None, :], Br[:, None], C, [[0.0]]))
    return StepPrediction(float(info["Overshoot"]), float(info["PeakTime"]))


def design_summary(controller: str, params: AeroParams, dt: float = 0.02) -> dict[str, Any]:
    """What a report says of a design on the nominal ``params``: its states, weights, gain, closed-loop poles,
    loop margins and, but for MPC, the linear step the model predicts (``halfquad design`` prints the same).

    ``controller`` is ``"lqr"``, ``"lqi"`` or ``"mpc"``; MPC's figures are those of its sampled unconstrained
    law at ``dt`` (its design needs no solver).  Numbers are plain floats (``inf`` where a margin is unbounded).
    """
    from .lqr import design_lqi, design_lqr
    from .mpc import design_mpc

    if controller not in ("lqr", "lqi", "mpc"):
        raise ValueError(f"unknown controller {controller!r}; allowed: ['lqi', 'lqr', 'mpc']")
    lag = model.has_lag(params)
    if controller == "mpc":
        d = design_mpc(dt, params)
        K, Q, R, integral, sampled = d.K, d.Q, d.R, True, dt
        poles = np.linalg.eigvals(d.A - d.B @ d.K[None, :])
    else:
        lq = (design_lqr if controller == "lqr" else design_lqi)(params)
        K, Q, R, integral, sampled, poles = lq.K, lq.Q, lq.R, lq.integral, None, lq.poles
    states = ["int(psi - r)"] if integral else []
    states += ["psi - r", "psi'", *(["v"] if lag else [])]
    m = loop_margins(K, params, integral, sampled)
    out: dict[str, Any] = {
        "controller": controller,
        "states": states,
        "Q": [float(q) for q in np.diag(Q)],
        "R": float(np.asarray(R).reshape(-1)[0]),
        "K": [float(k) for k in K],
        "poles": [[float(complex(p).real), float(complex(p).imag)] for p in poles],
        "poles_domain": "z (sampled at dt)" if sampled else "s (continuous)",
        "margins": {
            "gain": float(m.gain_margin),
            "phase_deg": float(m.phase_margin_deg),
            "crossover_rad_s": float(m.crossover_rad_s),
            "delay_s": float(m.delay_margin_s),
            "stable": bool(m.stable),
        },
        "thrust_lag_s": float(params.thrust_lag),
    }
    if sampled is None:
        s = step_prediction(K, params, integral)
        out["predicted_step"] = {"overshoot_pct": float(s.overshoot_pct), "peak_time_s": float(s.peak_time_s)}
    if sampled is not None:
        out["dt"] = float(dt)
    return out
