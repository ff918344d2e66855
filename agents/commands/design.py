"""``halfquad design``: a classical controller's gains from the specs, its margins and predicted step."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

import halfquad_gym
from agents.commands.args import add_profile_arg, positive_float
from baselines import BASELINES

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Add the ``design`` subcommand to the ``halfquad`` parser."""
    d = sub.add_parser("design", help="design a classical controller and print its gains")
    d.add_argument(
        "controller",
        choices=[name for name, entry in BASELINES.items() if entry.designable],
        help="what to design; each prints its gains, its loop margins on the lag-aware model and, but "
        "MPC, the step the linear model predicts",
    )
    d.add_argument("--po", type=float, default=7.5, help="percent overshoot spec for PD (default 7.5)")
    d.add_argument("--tp", type=positive_float, default=1.25, help="peak time spec for PD, s (default 1.25)")
    d.add_argument("--q", type=float, nargs="+", help="LQR/LQI/MPC state weights (diagonal of Q)")
    d.add_argument("--r", type=positive_float, help="LQR/LQI/MPC input weight R")
    d.add_argument("--horizon", type=int, default=50, help="MPC prediction horizon, periods (default 50)")
    d.add_argument("--dt", type=positive_float, help="MPC control period, s (default 0.02)")
    add_profile_arg(d, ": its nominal Jy, Dy, Kyp")
    d.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from baselines import design_lqi, design_lqr, design_pd
    from baselines.analysis import pd_gain

    prof = halfquad_gym.params.get_profile(args.profile)
    p = prof.nominal
    if args.controller == "mpc":
        return _design_mpc(args, prof.name, p)
    if args.controller == "pd":
        d = design_pd(po=args.po, tp=args.tp, params=p)
        print(f"% PD design for PO = {args.po} %, tp = {args.tp} s (half_quad_pd_design.m)")
        print(f"zeta =\n    {d.zeta:.4f}\nwn =\n    {d.wn:.4f}\nkp =\n   {d.kp:.4f}\nkd =\n   {d.kd:.4f}")
        _print_analysis(pd_gain(d.kp, d.kd, p), p, prof.name, integral=False)
        return 0
    fn = design_lqr if args.controller == "lqr" else design_lqi
    lq = fn(p, Q=tuple(args.q) if args.q else None, R=args.r)
    states = "[psi - r, psi'" if args.controller == "lqr" else "[int(psi - r), psi - r, psi'"
    states += ", v]" if lq.lag else "]"
    print(f"{args.controller.upper()} on the nominal model of '{prof.name}', x = {states}")
    if lq.lag:
        print(f"  v: the drive behind the {p.thrust_lag:g} s rotor lag, estimated from the commands sent")
    print(f"Q = diag({', '.join(f'{v:g}' for v in np.diag(lq.Q))}), R = {lq.R[0, 0]:g}")
    print("K = [" + ", ".join(f"{k:.4f}" for k in lq.K) + "]   (u = -K x, V per unit state)")
    print("closed-loop poles: " + ", ".join(f"{complex(e):.4f}".strip("()") for e in lq.poles))
    _print_analysis(lq.K, p, prof.name, integral=lq.integral)
    return 0


def _print_analysis(
    K: np.ndarray, p: halfquad_gym.AeroParams, profile: str, integral: bool, dt: float | None = None
) -> None:
    """The design's margins and predicted step on the lag-aware model (:mod:`baselines.analysis`)."""
    from baselines.analysis import loop_margins, step_prediction

    lag = f"with its {p.thrust_lag:g} s rotor lag" if p.thrust_lag > 0 else "without rotor lag"
    m = loop_margins(K, p, integral, dt)
    if math.isinf(m.gain_margin):
        gm = "inf"
    elif m.gain_margin >= 1:
        gm = f"{m.gain_margin:.3g} ({20 * math.log10(m.gain_margin):.1f} dB)"
    else:  # the phase crosses -180 deg below the crossover: the loop goes unstable if its gain drops that far
        gm = f"down to {m.gain_margin:.3g} of the design ({20 * math.log10(m.gain_margin):.1f} dB)"
    where = f"sampled at {dt:g} s" if dt is not None else "continuous"
    print(f"loop at the plant input, on the model of '{profile}' {lag} ({where}):")
    print(
        f"  gain margin {gm}, phase margin {m.phase_margin_deg:.1f} deg at {m.crossover_rad_s:.3g} rad/s, "
        f"delay margin {m.delay_margin_s:.3f} s" + ("" if m.stable else "; the closed loop is UNSTABLE")
    )
    if dt is None:
        s = step_prediction(K, p, integral)
        print("predicted step (linear, no saturation or friction):")
        print(f"  PO {s.overshoot_pct:.1f} %, t_p {s.peak_time_s:.2f} s (specs: PO <= 7.5 %, t_p <= 2 s)")


def _design_mpc(args: argparse.Namespace, profile: str, p: halfquad_gym.AeroParams) -> int:
    from baselines.mpc import HEADROOM, SATURATION_BUDGET, SOLVER_SETTINGS, design_mpc

    dt = args.dt if args.dt is not None else 0.02
    d = design_mpc(dt, p, Q=tuple(args.q) if args.q else None, R=args.r, horizon=args.horizon)
    states = "[int(psi - r), psi - r, psi'" + (", v]" if d.A.shape[0] == 4 else "]")
    print(f"MPC on the nominal model of '{profile}', x = {states}, ZOH at dt = {dt:g} s")
    print(
        f"horizon N = {d.horizon} ({d.horizon * dt:g} s); stage cost Q dt, R dt with "
        f"Q = diag({', '.join(f'{v:g}' for v in np.diag(d.Q))}), R = {d.R[0, 0]:g}"
    )
    print(
        "terminal cost P = discrete Riccati solution; unconstrained law K = ["
        + ", ".join(f"{k:.4f}" for k in d.K)
        + "]"
    )
    print(
        f"input bound |u| <= {p.voltage_limit:g} V; after {SATURATION_BUDGET:g} s at the limit per setpoint, "
        f"|u| <= {HEADROOM * p.voltage_limit:.2f} V"
    )
    poles = np.linalg.eigvals(d.A - d.B @ d.K[None, :])
    print("closed-loop poles without an active bound: " + ", ".join(f"{complex(e):.4f}".strip("()") for e in poles))
    print(
        "QP: "
        + ", ".join(f"{k}={v}" for k, v in SOLVER_SETTINGS.items() if k != "verbose")
        + " (OSQP, warm-started; no solve where the unconstrained plan is within the bound)"
    )
    _print_analysis(d.K, p, profile, integral=True, dt=dt)
    return 0
