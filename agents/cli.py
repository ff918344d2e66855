"""The ``halfquad`` command line: design, eval, train, compare, identify, run, check, report, sweep and bench."""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

import halfquad_gym
from baselines import BASELINES

from .device import add_deprecated_alias, add_profile_arg, check_outputs, seed_arg
from .policies import POLICY_HELP

#: what --seed of eval and compare sets
SEED_HELP = "seed of the scoring: the plants a randomised profile draws and the sensors' noise (default 0)"

if TYPE_CHECKING:
    from halfquad_gym.benchmark import Scorecard

__all__ = ["main", "build_parser"]


# --------------------------------------------------------------------------- design
def _cmd_design(args: argparse.Namespace) -> int:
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


def _print_analysis(K: np.ndarray, p: halfquad_gym.AeroParams, profile: str, integral: bool,
                    dt: float | None = None) -> None:  # fmt: skip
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
    print(f"  gain margin {gm}, phase margin {m.phase_margin_deg:.1f} deg at {m.crossover_rad_s:.3g} rad/s, "
          f"delay margin {m.delay_margin_s:.3f} s" + ("" if m.stable else "; the closed loop is UNSTABLE"))  # fmt: skip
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
    print(f"horizon N = {d.horizon} ({d.horizon * dt:g} s); stage cost Q dt, R dt with "
          f"Q = diag({', '.join(f'{v:g}' for v in np.diag(d.Q))}), R = {d.R[0, 0]:g}")  # fmt: skip
    print("terminal cost P = discrete Riccati solution; unconstrained law K = [" + ", ".join(f"{k:.4f}" for k in d.K)
          + "]")  # fmt: skip
    print(f"input bound |u| <= {p.voltage_limit:g} V; after {SATURATION_BUDGET:g} s at the limit per setpoint, "
          f"|u| <= {HEADROOM * p.voltage_limit:.2f} V")  # fmt: skip
    poles = np.linalg.eigvals(d.A - d.B @ d.K[None, :])
    print("closed-loop poles without an active bound: " + ", ".join(f"{complex(e):.4f}".strip("()") for e in poles))
    print("QP: " + ", ".join(f"{k}={v}" for k, v in SOLVER_SETTINGS.items() if k != "verbose")
          + " (OSQP, warm-started; no solve where the unconstrained plan is within the bound)")  # fmt: skip
    _print_analysis(d.K, p, profile, integral=True, dt=dt)
    return 0


# --------------------------------------------------------------------------- eval / compare
def _print_card(card: Scorecard) -> None:
    print(card.to_markdown())


def _cmd_eval(args: argparse.Namespace) -> int:
    from halfquad_gym.benchmark import run_protocol
    from halfquad_gym.params import get_profile
    from halfquad_gym.plots import plot_step_response

    from .policies import load_policy

    check_outputs({"--json": args.json, "--csv": args.csv, "--plot": args.plot})
    policy, dt = load_policy(args.policy, dt=args.dt, params=get_profile(args.profile).nominal)
    card = run_protocol(policy, profile=args.profile, dt=dt, seed=args.seed, name=args.policy,
                        steps_deg=args.steps_deg, start_yaws_deg=args.start_yaw_deg)  # fmt: skip
    _print_card(card)
    stats = getattr(policy, "stats", None)
    if isinstance(stats, dict) and "fallbacks" in stats:  # MPC: every failed solve is counted, never hidden
        print(f"{args.policy}: {stats['solves']} QP solves over {stats['steps']} planned steps, "
              f"{stats['fallbacks']} fallbacks to the clipped LQ law")  # fmt: skip
    if args.json:
        card.save_json(args.json)
        print(f"wrote {args.json}")
    if args.csv:
        card.save_csv(args.csv)
        print(f"wrote {args.csv}")
    if args.plot:
        plot_step_response(card, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .evaluate import compare

    check_outputs(dirs={"--out": args.out})
    compare(args.policies, profile=args.profile, out=args.out, seed=args.seed, dt=args.dt, extended=args.extended)
    return 0


# --------------------------------------------------------------------------- bench
def _cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    names = list(bench.BENCHMARKS) if args.which == "all" else [args.which]
    print(f"machine: {bench.machine()}")
    for name in names:
        bench.BENCHMARKS[name](args)
        print()
    return 0


def _positive_float(text: str) -> float:
    v = float(text)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``halfquad`` (one subparser per subcommand)."""
    from . import bench

    parser = argparse.ArgumentParser(
        prog="halfquad",
        description="Quanser Aero half-quadrotor: environment, classical baselines and RL training.",
    )
    parser.add_argument("--version", action="version", version=f"halfquad_gym {halfquad_gym.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser("design", help="design a classical controller and print its gains")
    d.add_argument("controller", choices=[name for name, entry in BASELINES.items() if entry.designable],
                   help="what to design; each prints its gains, its loop margins on the lag-aware model and, but "
                   "MPC, the step the linear model predicts")  # fmt: skip
    d.add_argument("--po", type=float, default=7.5, help="percent overshoot spec for PD (default 7.5)")
    d.add_argument("--tp", type=_positive_float, default=1.25, help="peak time spec for PD, s (default 1.25)")
    d.add_argument("--q", type=float, nargs="+", help="LQR/LQI/MPC state weights (diagonal of Q)")
    d.add_argument("--r", type=_positive_float, help="LQR/LQI/MPC input weight R")
    d.add_argument("--horizon", type=int, default=50, help="MPC prediction horizon, periods (default 50)")
    d.add_argument("--dt", type=_positive_float, help="MPC control period, s (default 0.02)")
    add_profile_arg(d, ": its nominal Jy, Dy, Kyp")
    d.set_defaults(func=_cmd_design)

    e = sub.add_parser("eval", help="score a policy with the benchmark protocol")
    e.add_argument("--policy", required=True, help=POLICY_HELP)
    add_profile_arg(e)
    e.add_argument(
        "--dt",
        type=_positive_float,
        help="control period of the baselines, s (default 0.02; an agent runs at its training dt)",
    )
    e.add_argument("--seed", type=seed_arg, default=0, help=SEED_HELP)
    e.add_argument(
        "--steps-deg",
        type=float,
        nargs="+",
        default=[10.0, 45.0, 90.0],
        metavar="DEG",
        help="step sizes of the step tests, deg (default 10 45 90)",
    )
    e.add_argument(
        "--start-yaw-deg",
        type=float,
        nargs="+",
        default=[0.0],
        metavar="DEG",
        help="yaws the step tests start from, deg (default 0)",
    )
    e.add_argument("--json", help="write the scorecard as JSON")
    e.add_argument(
        "--csv",
        help="write every test's time series as CSV (test, plant, t, reference, yaw, gyro, voltage; angles in rad)",
    )
    e.add_argument("--plot", help="write the lab_square step response as PNG")
    e.set_defaults(func=_cmd_eval)

    c = sub.add_parser("compare", help="score several policies and overlay their step responses")
    c.add_argument("--policies", nargs="+", required=True, metavar="POLICY",
                   help=f"the policies to score, each one of: {POLICY_HELP}")  # fmt: skip
    add_profile_arg(c)
    c.add_argument("--dt", type=_positive_float, help="control period of the baselines, s (default 0.02)")
    c.add_argument("--seed", type=seed_arg, default=0, help=SEED_HELP)
    c.add_argument("--out", required=True, help="directory for scorecard.md, compare.json and the figures")
    c.add_argument("--extended", action="store_true",
                   help="also the disturbance and tracking suites, t_p over the time-optimal limit and compute time "
                   "(default: the lab suite, the protocol, alone)")  # fmt: skip
    add_deprecated_alias(c, "--suite", "--extended", "extended", values={"lab": False, "extended": True})
    c.set_defaults(func=_cmd_compare)

    b = sub.add_parser("bench", help="speed benchmarks against Gymnasium's own environments")
    b.add_argument("which", nargs="?", default="all", choices=["all", *bench.BENCHMARKS],
                   help="which benchmark (default all)")  # fmt: skip
    b.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement round")
    b.set_defaults(func=_cmd_bench)

    for extra in _extra_parsers():
        extra(sub)
    return parser


def _extra_parsers() -> list:
    """The ``add_parser`` of each subcommand kept in a module of its own (the others are built in this file)."""
    from . import animate, check, identify, report, run, sweep, train

    return [
        identify.add_parser,
        animate.add_parser,
        train.add_parser,
        run.add_parser,
        check.add_parser,
        report.add_parser,
        sweep.add_parser,
    ]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfquad`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    from halfquad_gym.hardware import HardwareUnavailable

    from .training.learners import LearnerFailed

    try:
        return int(args.func(args) or 0)
    except HardwareUnavailable as exc:  # Quanser's SDK missing, or its C runtime: no card was opened
        print(f"halfquad {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, LearnerFailed) as exc:
        print(f"halfquad {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # an optional extra that is not installed: the message names it
        from halfquad_gym.extras import missing_extra_text

        engine = "--engine jax" if getattr(args, "engine", None) == "jax" else None
        print(f"halfquad {args.command}: error: {missing_extra_text(exc, engine)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"halfquad {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head & co.
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
