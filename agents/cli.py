"""The ``halfquad`` command line: a loop over the subcommands of :mod:`agents.commands`.

Each subcommand is a module there, with its parser and its run.  This module builds
the parser from them and runs the one named, turning the errors a user can fix into one
line that says what was wrong (exit 2), without a traceback.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import sys

import halfquad_gym
from agents.commands import COMMANDS

__all__ = ["main", "console_main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``halfquad`` (one subparser per module of :mod:`agents.commands`)."""
    parser = argparse.ArgumentParser(
        prog="halfquad",
        description="Quanser Aero half-quadrotor: environment, classical baselines and RL training.",
    )
    parser.add_argument("--version", action="version", version=f"halfquad_gym {halfquad_gym.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"agents.commands.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one ``halfquad`` command (``argv``: its arguments; default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    from agents.training.learners import LearnerFailed
    from halfquad_gym.hardware import HardwareUnavailable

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


def console_main(argv: list[str] | None = None) -> int:
    """Entry point of the ``halfquad`` console script and of ``python train.py``: :func:`main`, and then the
    process's objects frozen for its exit.

    The interpreter's last garbage collections walk every object alive at the exit; the
    JAX engine's libraries hold millions, and their walk took about 1.6 s of a 10 s run
    (2-core AMD EPYC).  :func:`gc.freeze` moves them out of the collector's sight, so the
    process ends at once; nothing is collected after the command anyway.  In-process
    callers (tests) call :func:`main`, which freezes nothing.
    """
    code = main(argv)
    gc.freeze()
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console_main())
