"""The ``halfquad`` command line: design, eval, train, compare, identify and bench."""

from __future__ import annotations

import argparse
import sys

import halfquad_gym

__all__ = ["main", "build_parser"]


def _cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    names = list(bench.BENCHMARKS) if args.which == "all" else [args.which]
    print(f"machine: {bench.machine()}")
    for name in names:
        bench.BENCHMARKS[name](args)
        print()
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``halfquad`` (one subparser per subcommand)."""
    from . import bench

    parser = argparse.ArgumentParser(
        prog="halfquad",
        description="Quanser Aero half-quadrotor: environment, classical baselines and RL training.",
    )
    parser.add_argument("--version", action="version", version=f"halfquad_gym {halfquad_gym.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    b = sub.add_parser("bench", help="speed benchmarks against Gymnasium's own environments")
    b.add_argument("which", nargs="?", default="all", choices=["all", *bench.BENCHMARKS])
    b.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement round")
    b.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfquad`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"halfquad {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"halfquad {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
