"""Linear MPC with integral action and a hard voltage bound, solved by OSQP.

Design (on the nominal model only, like every baseline):

* The LQI model over ``x = [z, psi - r, psi']`` (:func:`~baselines.lqr.lqi_system`),
  discretised with zero-order hold at the control period (``control.c2d``).  With a
  rotor lag the model's lagged drive joins it, ``[z, psi - r, psi', v]``, estimated from
  the commands sent (:class:`~baselines.lqr.DriveEstimate`), with the lag-aware LQI's
  default weights (:data:`~baselines.lqr.LAG_LQI_Q`, :data:`~baselines.lqr.LAG_LQ_R`).
* Over a horizon of ``N = 50`` periods (1 s at 50 Hz: longer than any braking from the
  rates the lab's steps reach), minimise ``sum x_k' Qd x_k + Rd u_k^2`` plus the terminal
  cost ``x_N' P x_N``, with ``Qd = Q dt`` and ``Rd = R dt`` from LQI's weights
  (``Q = diag(2, 236, 2.3)``, ``R = 0.063``) and ``P`` the discrete Riccati solution
  (``control.dlqr``), subject to ``|u_k| <= u_max``.  Without an active bound the plan is
  the discrete LQI law, and its first input is applied (receding horizon).
* Offset-free through the friction: the integrator state ``z`` integrates ``psi - r``
  within 0.9 deg of the setpoint (LQI's integral separation, for the same reason: a
  wider band creeps the yaw through its static friction long after the step).
* The saturation budget: the lab allows the voltage at its limit only "for a short
  instant" (0.5 s per step, counted from 99 % of the limit).  The controller counts its
  own time at 99 % or beyond since the last setpoint change; once that reaches
  ``saturation_budget`` (0.4 s, a margin below the spec) its bound drops to 98.5 % of
  the limit, which never counts as saturated, until the next setpoint.

The QP in its condensed form has the ``N`` inputs as variables, Hessian
``H = G' Qbar G + Rbar`` and linear term ``F x0``.  Where the unconstrained optimum
``-H^-1 F x0`` already lies within the bound it *is* the constrained optimum, and no solver
runs (this is exact, not a heuristic); otherwise OSQP (``osqp``) solves it, warm-started
from the previous plan shifted by one period, with ``eps_abs = eps_rel = 1e-8``, at most
4000 iterations and polishing off (OSQP prints a line whenever there is nothing to
polish).  A solve that does not report success falls back to the LQ law clipped to the
bound (what LQI would apply) and is counted in :attr:`MPCController.stats`, never hidden.

Needs the optional extra: ``pip install "halfquad_gym[mpc]"``.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import control
import numpy as np

from halfquad_gym import model
from halfquad_gym.params import AeroParams, validate_dt
from halfquad_gym.specs import SATURATION_FRACTION

from .common import OBS, new_setpoint, stateful_inputs, to_action
from .lqr import INTEGRAL_BAND, DriveEstimate, check_weights, default_weights, lqi_system

__all__ = ["MPCDesign", "design_mpc", "MPCController", "HORIZON", "SATURATION_BUDGET", "SOLVER_SETTINGS"]

HORIZON = 50
#: time at the voltage limit allowed per setpoint, s (the lab's spec is 0.5 s)
SATURATION_BUDGET = 0.4
#: the bound once the budget is spent, as a fraction of the limit (below SATURATION_FRACTION)
HEADROOM = 0.985
#: OSQP's settings (``osqp.OSQP.setup``)
SOLVER_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-8,
    "eps_rel": 1e-8,
    "max_iter": 4000,
    "polishing": False,
    "verbose": False,
}
#: a solve counts as a success with these OSQP statuses (solved; solved inaccurate is a fallback)
_SOLVED = 1


class MPCDesign(NamedTuple):
    """The condensed QP of :func:`design_mpc` and the weights it came from."""

    A: np.ndarray  #: 3x3 discrete model over [z, psi - r, psi'] (4x4 with the lagged drive v)
    B: np.ndarray  #: 3x1
    K: np.ndarray  #: the discrete LQ gain (u = -K x), the plan's law without an active bound
    P: np.ndarray  #: terminal cost (discrete Riccati solution)
    H: np.ndarray  #: N x N Hessian of the condensed QP
    F: np.ndarray  #: N x 3: the linear term is F x0
    U: np.ndarray  #: N x 3: the unconstrained plan is -U x0 (U = H^-1 F)
    Q: np.ndarray
    R: np.ndarray
    dt: float
    horizon: int
    #: the nominal plant (its lag decides the states)
    params: AeroParams = AeroParams()


def design_mpc(
    dt: float = 0.02, params: AeroParams | None = None, Q: Any = None, R: Any = None, horizon: int = HORIZON
) -> MPCDesign:
    """The MPC's discrete model, terminal cost and condensed QP (see the module doc).

    Parameters
    ----------
    dt : float
        Control period, s.
    params : AeroParams, optional
        Nominal plant.
    Q, R :
        Continuous LQI weights over ``[z, psi - r, psi']`` (and ``v`` with a lag) and the
        input, as for :func:`~baselines.lqr.design_lqi` (its defaults where omitted); the
        stage cost uses ``Q dt`` and ``R dt``.
    horizon : int
        Prediction horizon, periods (at least 1).
    """
    dt = validate_dt(dt)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive number of periods, got {horizon!r}")
    p = params if params is not None else AeroParams()
    q0, r0 = default_weights(p, integral=True)
    Ac, Bc = lqi_system(p)
    n = Ac.shape[0]
    Qc, Rc = check_weights(q0 if Q is None else Q, r0 if R is None else R, n, model.has_lag(p))
    d = control.c2d(control.ss(Ac, Bc, np.eye(n), np.zeros((n, 1))), dt, method="zoh")
    A, B = np.asarray(d.A), np.asarray(d.B)
    Qd, Rd = Qc * dt, Rc * dt
    K, P, _ = control.dlqr(A, B, Qd, Rd)
    N = int(horizon)
    # x_k = A^k x0 + sum_{j<k} A^(k-1-j) B u_j for k = 1..N
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    G = np.zeros((n * N, N))
    for k in range(1, N + 1):
        for j in range(k):
            G[n * (k - 1) : n * k, j] = (powers[k - 1 - j] @ B)[:, 0]
    Phi = np.vstack(powers[1:])
    Qbar = np.kron(np.eye(N), Qd)
    Qbar[-n:, -n:] = P
    H = G.T @ Qbar @ G + Rd[0, 0] * np.eye(N)
    H = (H + H.T) / 2
    F = G.T @ Qbar @ Phi
    return MPCDesign(A, B, np.asarray(K).reshape(-1), np.asarray(P), H, F, np.linalg.solve(H, F), Qc, Rc, dt, N, p)


def _osqp() -> Any:
    try:
        import osqp
    except ImportError:
        raise ImportError('the MPC baseline needs OSQP: pip install "halfquad_gym[mpc]"') from None
    return osqp


class MPCController:
    """The MPC of :func:`design_mpc` as a stateful SB3-style policy.

    ``state`` is an ``(n, 2)`` array per environment of ``[z, t_sat]``: the integrator
    and the time spent at 99 % of the limit or beyond since the last setpoint change.
    With a rotor lag it is ``(n, 3)``, ``[z, t_sat, v]`` with the drive estimate ``v``.
    The solvers (one per row, for its warm start) live in the controller.
    ``always_solve=True`` runs OSQP at every step, even where the unconstrained plan is
    the answer (to measure the solver, ``benchmarks/bench_mpc.py``).

    Attributes
    ----------
    stats : dict
        ``steps`` (rows x periods planned), ``unconstrained`` (plans that needed no
        solver), ``solves`` (OSQP runs), ``fallbacks`` (solves that failed: the clipped LQ
        law was applied instead), ``max_iterations`` (the most OSQP took) and
        ``solve_times`` (each run's wall time, s).
    """

    def __init__(
        self,
        design: MPCDesign,
        params: AeroParams | None = None,
        band: float = INTEGRAL_BAND,
        saturation_budget: float | None = SATURATION_BUDGET,
        settings: dict[str, Any] | None = None,
        always_solve: bool = False,
    ) -> None:
        self.osqp = _osqp()
        if not band > 0:
            raise ValueError(f"band must be a positive angle in rad, got {band!r}")
        if saturation_budget is not None and not (saturation_budget >= 0 and math.isfinite(saturation_budget)):
            raise ValueError(f"saturation_budget must be None or a nonnegative time in s, got {saturation_budget!r}")
        self.design = design
        self.dt = design.dt
        self.band = float(band)
        self.budget = saturation_budget
        self.voltage_limit = (params or AeroParams()).voltage_limit
        self.settings = {**SOLVER_SETTINGS, **(settings or {})}
        self.always_solve = bool(always_solve)
        self.drive = DriveEstimate(design.params, design.dt) if model.has_lag(design.params) else None
        self._solvers: dict[int, Any] = {}
        self._plans: dict[int, np.ndarray] = {}
        self.stats: dict[str, Any] = {}
        self.reset_stats()

    def reset_stats(self) -> None:
        """Zero :attr:`stats`."""
        self.stats = {
            "steps": 0,
            "unconstrained": 0,
            "solves": 0,
            "fallbacks": 0,
            "max_iterations": 0,
            "solve_times": [],
        }

    def _solver(self, row: int, q: np.ndarray, bound: float) -> Any:
        s = self._solvers.get(row)
        N = self.design.horizon
        lo, hi = np.full(N, -bound), np.full(N, bound)
        if s is None:
            import scipy.sparse as sp

            s = self.osqp.OSQP()
            s.setup(sp.csc_matrix(np.triu(self.design.H)), q, sp.identity(N, format="csc"), lo, hi, **self.settings)
            self._solvers[row] = s
        else:
            s.update(q=q, l=lo, u=hi)
        return s

    def plan(self, x0: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """The first input of each row's plan from ``x0`` (``(n, 3)``, ``(n, 4)`` with a lag) within
        ``|u| <= bound`` (V, per row)."""
        d = self.design
        U = -x0 @ d.U.T  # unconstrained plans, (n, N)
        u0 = U[:, 0].copy()
        n = x0.shape[0]
        self.stats["steps"] += n
        active = np.arange(n) if self.always_solve else np.flatnonzero(np.abs(U).max(axis=1) > bound)
        self.stats["unconstrained"] += n - active.size
        for i in active.tolist():
            q = d.F @ x0[i]
            s = self._solver(i, q, float(bound[i]))
            prev = self._plans.get(i)
            if prev is not None:
                s.warm_start(x=np.clip(np.append(prev[1:], prev[-1]), -bound[i], bound[i]))
            t0 = time.perf_counter()
            res = s.solve(raise_error=False)  # a failed solve is a counted fallback, not an exception
            self.stats["solve_times"].append(time.perf_counter() - t0)
            self.stats["solves"] += 1
            self.stats["max_iterations"] = max(self.stats["max_iterations"], int(res.info.iter))
            if res.info.status_val == _SOLVED and res.x is not None and np.all(np.isfinite(res.x)):
                self._plans[i] = res.x
                u0[i] = float(np.clip(res.x[0], -bound[i], bound[i]))
            else:
                self.stats["fallbacks"] += 1
                self._plans.pop(i, None)
                u0[i] = float(np.clip(-d.K @ x0[i], -bound[i], bound[i]))
        return u0

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol with ``state`` = ``[z, t_sat]`` (``[z, t_sat, v]`` with a lag) per env."""
        o, single, start, st = stateful_inputs(obs, state, episode_start, 2 if self.drive is None else 3)
        moved = new_setpoint(o, start)
        e, gyro = o[:, OBS["error"]], o[:, OBS["gyro_rate"]]
        z = np.where(moved, 0.0, st[:, 0])
        z = np.where(np.abs(e) <= self.band, z - e * self.dt, z)
        t_sat = np.where(moved, 0.0, st[:, 1])
        for i in np.flatnonzero(moved).tolist():  # a new setpoint: no warm start from the old plan
            self._plans.pop(i, None)
        vmax = self.voltage_limit
        if self.budget is None:
            bound = np.full(len(e), vmax)
        else:
            bound = np.where(t_sat + self.dt <= self.budget + 1e-9, vmax, HEADROOM * vmax)
        x0 = [z, -e, gyro]
        if self.drive is not None:
            x0.append(self.drive.update(st[:, 2], o[:, OBS["prev_action"]] * vmax, start))
        u = self.plan(np.stack(x0, axis=1), bound)
        t_sat = t_sat + np.where(np.abs(u) >= SATURATION_FRACTION * vmax, self.dt, 0.0)
        return to_action(u, vmax, single), np.stack([z, t_sat, *x0[3:]], axis=1)
