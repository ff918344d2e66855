"""``halfquad eval``: one policy through the benchmark protocol, its scorecard and figures."""

from __future__ import annotations

import argparse
from typing import Any

from agents.commands.args import SEED_HELP, add_profile_arg, check_outputs, positive_float, seed_arg
from agents.policies.loading import POLICY_HELP

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Add the ``eval`` subcommand to the ``halfquad`` parser."""
    e = sub.add_parser("eval", help="score a policy with the benchmark protocol")
    e.add_argument("--policy", required=True, help=POLICY_HELP)
    add_profile_arg(e)
    e.add_argument(
        "--dt",
        type=positive_float,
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
    e.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import run_protocol
    from halfquad_gym.params import get_profile
    from halfquad_gym.plots import plot_step_response

    check_outputs({"--json": args.json, "--csv": args.csv, "--plot": args.plot})
    policy, dt = load_policy(args.policy, dt=args.dt, params=get_profile(args.profile).nominal)
    card = run_protocol(
        policy,
        profile=args.profile,
        dt=dt,
        seed=args.seed,
        name=args.policy,
        steps_deg=args.steps_deg,
        start_yaws_deg=args.start_yaw_deg,
    )
    print(card.to_markdown())
    stats = getattr(policy, "stats", None)
    if isinstance(stats, dict) and "fallbacks" in stats:  # MPC: every failed solve is counted, never hidden
        print(
            f"{args.policy}: {stats['solves']} QP solves over {stats['steps']} planned steps, "
            f"{stats['fallbacks']} fallbacks to the clipped LQ law"
        )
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
