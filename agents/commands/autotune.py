"""``halfquad autotune --hardware``: the whole loop on the Aero at hand, and its lab report.

The wiring check, identification with its intervals, LQI and MPC designed on the
identified model, an agent trained on the identified profile, each controller checked
in simulation and then run on the device on the lab's ``lab_square`` test, and a report
(:mod:`agents.autotune`).  ``--simulated-card`` runs the same loop without a device.
"""

from __future__ import annotations

import argparse
from typing import Any

from agents.commands.args import add_bootstrap_arg, add_hardware_args, profile_arg, seed_arg

__all__ = ["add_parser", "run", "card_flags", "TRAIN_STEPS"]

#: the training's default budget of environment steps (it stops at spec long before on the shipped agents)
TRAIN_STEPS = 300_000

#: the flags of add_hardware_args that the loop passes on to every hardware stage: (flag, dest, takes a value)
_CARD_FLAGS = (
    ("--simulated-card", "simulated_card", False),
    ("--virtual-clock", "virtual_clock", False),
    ("--card", "card", True),
    ("--board", "board", True),
    ("--qlabs-port", "qlabs_port", True),
    ("--card-profile", "card_profile", True),
    ("--card-wiring", "card_wiring", True),
    ("--max-rate-deg", "max_rate_deg", True),
)


def add_parser(sub: Any) -> None:
    """Add the ``autotune`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser(
        "autotune",
        help="the whole loop on the Aero (--hardware): check, identify, design, train, run, and a report",
    )
    p.add_argument("--out", metavar="DIR", help="an empty folder for everything the loop writes (its report too)")
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="go on with the loop kept in DIR from its first unfinished stage (its settings are kept there)",
    )
    p.add_argument(
        "--profile",
        type=profile_arg,
        default=None,
        help="the model identification starts from (its Jy and the fields it does not identify); default: the "
        "checked card's device, aero2 on an Aero 2 and lab on an Aero 1",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "sb3", "jax"),
        default=None,
        help="how the agent trains: auto (default) fine-tunes the nearer Aero's shipped agent with SB3; jax "
        "trains from scratch with the JAX engine (an Aero 1 only); with --resume, changes it for the stages to do",
    )
    p.add_argument(
        "--train-steps",
        type=int,
        default=None,
        metavar="N",
        help=f"the training's budget of environment steps; it stops earlier at spec (default {TRAIN_STEPS}); with "
        "--resume, changes it for the stages to do",
    )
    add_bootstrap_arg(p, "bootstrap replicates of the identification's intervals (default 100)")
    p.add_argument("--seed", type=seed_arg, default=0, help="seed of the training and the scoring (default 0)")
    p.add_argument(
        "--card-logs",
        action="store_true",
        help="--simulated-card: keep the card's own record of the check and the identification as well, in "
        "DIR/card/ (each device run's is kept in DIR/runs/ always: the report scores its true yaw)",
    )
    add_hardware_args(p)
    p.set_defaults(func=run)


def card_flags(args: argparse.Namespace) -> list[str]:
    """The hardware flags of ``args``, as command-line words for every hardware stage of the loop."""
    from pathlib import Path

    words = ["--hardware"]
    for flag, dest, takes_value in _CARD_FLAGS:
        value = getattr(args, dest, None)
        if flag == "--card-profile" and not args.simulated_card:
            continue  # its default (lab) means nothing without a simulated card
        if takes_value and value is not None:
            text = str(value)
            if flag in ("--card-profile", "--card-wiring") and text.endswith(".json"):
                text = str(Path(text).resolve())  # the loop may resume from another folder
            words += [flag, text]
        elif not takes_value and value:
            words.append(flag)
    return words


def run(args: argparse.Namespace) -> int:
    """``halfquad autotune``."""
    from agents.autotune import Autotune

    if args.resume:
        given = [f for f, v in (("--out", args.out), ("--hardware", args.hardware)) if v]
        if given:
            raise ValueError(f"--resume DIR takes the loop's settings from DIR; leave out {', '.join(given)}")
        _check_training_args(args)
        loop = Autotune.resume(args.resume)
        changed = {k: v for k, v in (("engine", args.engine), ("train_steps", args.train_steps)) if v is not None}
        if changed:  # the training's settings, for the stages not yet done
            loop.settings.update(changed)
            loop.save()
            print("autotune: from here on " + ", ".join(f"{k} = {v}" for k, v in changed.items()), flush=True)
        return loop.run()
    if not args.out:
        raise ValueError("give --out DIR (an empty folder for the loop), or --resume DIR to go on with one")
    if not args.hardware:
        raise ValueError("autotune runs on a device: add --hardware (and --simulated-card to try it without one)")
    if args.hardware_config:
        raise ValueError("autotune writes its own hardware config with its wiring check; leave out --hardware-config")
    if args.card_log:
        raise ValueError("autotune keeps each device run's card log itself (runs/NAME.card.json); leave out --card-log")
    if args.card_logs and not args.simulated_card:
        raise ValueError("--card-logs keeps a simulated card's record: it needs --simulated-card")
    _check_training_args(args)
    if args.bootstrap < 10:
        raise ValueError(f"--bootstrap {args.bootstrap}: give at least 10 replicates (the report's intervals)")
    from agents.commands.args import hardware_config, make_card

    card = make_card(args, hardware_config(args, stored=False))  # the card flags checked before the folder is made
    if card is not None:
        card.close()  # a simulated card holds its board: each stage opens it again
    profile = args.profile
    if profile is not None and str(profile).endswith(".json"):
        from pathlib import Path

        profile = str(Path(profile).resolve())
    settings = {
        "card": card_flags(args),
        "profile": profile,
        "engine": args.engine or "auto",
        "train_steps": TRAIN_STEPS if args.train_steps is None else args.train_steps,
        "bootstrap": args.bootstrap,
        "seed": args.seed,
        "card_logs": bool(args.card_logs),
    }
    return Autotune.start(args.out, settings).run()


def _check_training_args(args: argparse.Namespace) -> None:
    if args.train_steps is not None and args.train_steps <= 0:
        raise ValueError(f"--train-steps must be a positive number of steps, got {args.train_steps}")
