"""Command-line plumbing shared by the commands: profiles, seeds, output paths, and the device flags.

``--hardware`` selects the real Aero through Quanser's HIL API;
``--hardware --simulated-card`` selects :class:`~halfquad_gym.hardware.SimulatedHIL`, the
card with the project's simulator behind it, so every hardware command can be tried
without a device.  ``--profile`` everywhere takes a profile name or a ``*.json`` profile
file (:meth:`~halfquad_gym.params.AeroParams.save`).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from halfquad_gym.deprecation import deprecation_text
from halfquad_gym.params import PROFILES, get_profile, is_profile_file

__all__ = [
    "add_deprecated_alias",
    "profile_arg",
    "add_profile_arg",
    "add_schedule_arg",
    "add_bootstrap_arg",
    "seed_arg",
    "check_outputs",
    "add_hardware_args",
    "make_card",
    "hardware_config",
    "kept_config_path",
    "PROFILE_HELP",
]


class _DeprecatedAlias(argparse.Action):
    """An old flag that still works for one release: it warns on stderr, and stores into the new flag's dest."""

    def __init__(
        self, option_strings: list[str], dest: str, new: str = "", values: dict[str, Any] | None = None, **kwargs: Any
    ) -> None:
        self.new, self.values = new, values or {}
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(f"warning: {deprecation_text(str(option_string), self.new)}", file=sys.stderr)
        if self.nargs == 0:
            values = True
        elif isinstance(values, str):
            values = self.values.get(values, values)
        setattr(namespace, self.dest, values)


def add_bootstrap_arg(p: Any, help_text: str) -> None:
    """``--bootstrap N``: the replicates of the identification's intervals (default 100)."""
    p.add_argument("--bootstrap", type=int, default=100, metavar="N", help=help_text)


def add_schedule_arg(p: Any) -> None:
    """``--schedule NAME``: how the episode's reference is drawn (``--reference`` in 0.4, for one release)."""
    from halfquad_gym.references import SCHEDULES

    p.add_argument(
        "--schedule",
        default="lab_square",
        choices=sorted(SCHEDULES),
        help="the schedule the episode's reference follows (default lab_square)",
    )
    add_deprecated_alias(p, "--reference", "--schedule", "schedule", values={k: k for k in SCHEDULES})


def add_deprecated_alias(
    parser: Any,
    old: str,
    new: str,
    dest: str,
    *,
    flag: bool = False,
    values: dict[str, Any] | None = None,
    **kwargs: Any,
) -> None:
    """``old`` as a deprecated alias of the flag ``new`` (whose ``dest`` it sets), kept for one release.

    ``flag``: ``new`` is an on/off flag, so ``old`` takes no value.  ``values`` maps the old
    flag's values to the new flag's (its keys are the old flag's choices).  Other keywords
    (``nargs``, ``type``, ``metavar``) as for ``add_argument``.
    """
    if flag:
        kwargs["nargs"] = 0
    if values:
        kwargs["choices"] = sorted(values)
    parser.add_argument(
        old,
        dest=dest,
        action=_DeprecatedAlias,
        new=new,
        values=values,
        default=argparse.SUPPRESS,
        help=f"deprecated alias of {new} (goes in the next release)",
        **kwargs,
    )


PROFILE_HELP = f"plant profile: one of {sorted(PROFILES)} or a *.json profile file"


def profile_arg(text: str) -> str:
    """argparse type of ``--profile``: a profile name or an existing, valid ``*.json`` profile file."""
    if text in PROFILES:
        return text
    if is_profile_file(text):
        if not os.path.isfile(text):
            raise argparse.ArgumentTypeError(f"no such profile file: {text}")
        try:
            get_profile(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text
    raise argparse.ArgumentTypeError(f"unknown profile {text!r}; allowed: {sorted(PROFILES)} or a *.json profile file")


def seed_arg(text: str) -> int:
    """argparse type of ``--seed``: an integer in [0, 2**32) (what Gymnasium and numpy accept)."""
    from agents.training.config import check_seed

    try:
        v = int(text)
        check_seed(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2**32), got {text!r}") from None
    return v


def check_outputs(files: dict[str, str | None] | None = None, dirs: dict[str, str | None] | None = None) -> None:
    """Fail before any work when an output cannot be written: ``{"--flag": path}`` for files and directories.

    A file's folder must exist or be creatable and be writable, and the path must not be a
    directory; a directory must not be an existing file.
    """
    from pathlib import Path

    for flag, path in (files or {}).items():
        if not path:
            continue
        p = Path(path)
        if p.is_dir():
            raise ValueError(f"{flag} {path}: is a directory; give a file name")
        parent = next((q for q in [p.parent, *p.parent.parents] if q.exists()), Path("."))
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise ValueError(f"{flag} {path}: cannot write there ({parent} is not a writable directory)")
    for flag, path in (dirs or {}).items():
        if not path:
            continue
        p = Path(path)
        if p.exists() and not p.is_dir():
            raise ValueError(f"{flag} {path}: is an existing file; give a directory")
        parent = next((q for q in [p, *p.parents] if q.exists()), Path("."))
        if not os.access(parent, os.W_OK):
            raise ValueError(f"{flag} {path}: cannot write there ({parent} is not writable)")


def add_profile_arg(p: argparse.ArgumentParser, role: str = "") -> None:
    """``--profile NAME|FILE.json`` (default ``lab``); ``role`` says what the command uses it for."""
    p.add_argument("--profile", type=profile_arg, default="lab", help=f"{PROFILE_HELP}{role} (default lab)")


def add_hardware_args(p: argparse.ArgumentParser) -> None:
    """``--hardware`` and the card's options."""
    from halfquad_gym.hardware import AERO2, QLABS_PORT, card_types

    g = p.add_argument_group("device (with --hardware)")
    g.add_argument("--hardware", action="store_true", help="run on the Aero through Quanser's HIL API")
    g.add_argument(
        "--hardware-config",
        metavar="FILE.json",
        help="the Aero's wiring and limits, as written by halfquad check --hardware (default: the one check "
        "kept in the user folder, else the Aero 2's)",
    )
    g.add_argument(
        "--card",
        default=None,
        help=f"HIL card type, one of {card_types()} (default {AERO2.card_type}), or qlabs: the QLabs virtual "
        f"{AERO2.device} ({AERO2.card_type} at board 0@tcpip://localhost:PORT)",
    )
    g.add_argument("--board", default=None, help="card identifier (default 0)")
    g.add_argument("--qlabs-port", type=int, default=None, help=f"--card qlabs: the QLabs port (default {QLABS_PORT})")
    g.add_argument(
        "--simulated-card",
        action="store_true",
        help="use SimulatedHIL (the simulator behind the HIL API) instead of a device",
    )
    g.add_argument(
        "--card-profile",
        type=profile_arg,
        default="lab",
        help="--simulated-card: the simulated Aero's plant (default lab)",
    )
    g.add_argument(
        "--card-wiring",
        metavar="FILE.json",
        help="--simulated-card: how the simulated Aero is really wired, as a hardware config file (default the "
        "Aero 2's); try halfquad check on a miswired Aero",
    )
    g.add_argument(
        "--virtual-clock",
        action="store_true",
        help="--simulated-card: a virtual clock (as fast as it computes) instead of real time",
    )
    g.add_argument("--card-log", help="--simulated-card: write the card's own record (writes, watchdog) as JSON")
    g.add_argument("--max-rate-deg", type=float, default=None, help="safety trip: largest yaw rate, deg/s (400)")


def kept_config_path(args: argparse.Namespace) -> Any:
    """Where ``halfquad check`` keeps the config of the card the flags name (a device, ``--simulated-card`` or
    ``--card qlabs``): :func:`~halfquad_gym.hardware.default_config_path`."""
    from halfquad_gym.hardware import default_config_path

    return default_config_path(args.simulated_card, args.card == "qlabs")


def hardware_config(args: argparse.Namespace, voltage_limit: float | None = None, *, stored: bool = True) -> Any:
    """The :class:`~halfquad_gym.hardware.HardwareConfig` the flags ask for.

    ``--hardware-config FILE`` first; without it, with ``stored``, the config that ``halfquad
    check --hardware`` kept in the user folder
    (:func:`~halfquad_gym.hardware.default_config_path`, said on stderr), else the Aero 2's
    defaults.  Then ``--card``, ``--board`` and the limits on top.  ``--card qlabs`` is the
    QLabs virtual Aero 2: card ``quanser_aero2_usb`` at board ``0@tcpip://localhost:18950``
    (``--qlabs-port``).
    """
    from halfquad_gym.hardware import AERO2, QLABS_PORT, HardwareConfig, qlabs_board

    if args.hardware_config:
        cfg = HardwareConfig.load(args.hardware_config)
    elif stored and args.hardware and (kept := kept_config_path(args)).is_file():
        cfg = HardwareConfig.load(kept)
        print(f"hardware config: {kept} (from halfquad check; --hardware-config FILE for another)", file=sys.stderr)
    else:
        cfg = HardwareConfig()
    changes: dict[str, Any] = {}
    if args.card == "qlabs":
        port = args.qlabs_port if args.qlabs_port is not None else QLABS_PORT
        changes.update(card=AERO2.card_type, board=qlabs_board(args.board or "0", port))
    else:
        if args.qlabs_port is not None:
            raise ValueError("--qlabs-port only makes sense with --card qlabs")
        if args.card is not None:
            changes["card"] = args.card
        if args.board is not None:
            changes["board"] = args.board
    if voltage_limit is not None:
        changes["voltage_limit"] = voltage_limit
    if args.max_rate_deg is not None:
        changes["max_rate_deg"] = args.max_rate_deg
    return replace(cfg, **changes)


def _make(flags: list[str]) -> str:
    """The verb for a list of flags: "--card only makes sense", "--card, --virtual-clock only make sense"."""
    return "makes" if len(flags) == 1 else "make"


def make_card(args: argparse.Namespace, config: Any) -> Any:
    """The card object: a :class:`~halfquad_gym.hardware.SimulatedHIL`, or ``None`` (the plant opens the real one)."""
    sim_flags = (
        ("--virtual-clock", args.virtual_clock),
        ("--card-log", args.card_log),
        ("--card-wiring", args.card_wiring),
    )
    sim_only = [f for f, v in sim_flags if v]
    if not args.hardware:
        extra = [*sim_only, *(["--simulated-card"] if args.simulated_card else [])]
        extra += [f for f, v in (("--hardware-config", args.hardware_config), ("--card", args.card)) if v]
        if extra:
            raise ValueError(f"{', '.join(extra)} only {_make(extra)} sense with --hardware")
        return None
    if not args.simulated_card:
        if sim_only:
            raise ValueError(f"{', '.join(sim_only)} only {_make(sim_only)} sense with --simulated-card")
        return None
    from halfquad_gym.hardware import HardwareConfig, SimulatedHIL, SimulatedHILError
    from halfquad_gym.hardware.card import open_error

    wiring = HardwareConfig.load(args.card_wiring) if args.card_wiring else None
    try:
        return SimulatedHIL(
            config.card,
            config.board,
            profile=args.card_profile,
            seed=args.seed,
            virtual_clock=args.virtual_clock,
            card_log=args.card_log,
            wiring=None if wiring is None else replace(wiring, card=config.card, board=config.board),
            exclusive=True,  # held against other processes, as a driver holds a card
        )
    except SimulatedHILError as exc:  # the board held by another run: a setup error, as on a real card
        raise open_error(config, exc) from None


#: what --seed of eval and compare sets
SEED_HELP = "seed of the scoring: the plants a randomised profile draws and the sensors' noise (default 0)"


def positive_float(text: str) -> float:
    """An argparse type: a finite positive number."""
    v = float(text)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


# --------------------------------------------------------------------------- the flags of TrainConfig
def reward_weights_arg(text: str | None) -> dict[str, float] | None:
    """``--reward-weights``: a JSON object, checked, kept as the weights that differ from the task's.

    None (the flag not given) is :data:`TRAINING_REWARD_WEIGHTS`; ``'{}'`` is the task's reward.
    """
    import json

    from agents.training.config import TRAINING_REWARD_WEIGHTS
    from halfquad_gym.task import RewardWeights

    if text is None:
        return dict(TRAINING_REWARD_WEIGHTS)

    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--reward-weights must be a JSON object such as '{{\"hold\": 0.25}}': {exc}") from None
    return RewardWeights.make(spec).changed() or None


def add_config_flags(p: Any, names: Sequence[str]) -> None:
    """The flags of TrainConfig's fields ``names`` (``--n-envs`` for ``n_envs``), each checked as the field is
    (:meth:`TrainConfig.validate`), defaulting to ``None``: not given."""
    from dataclasses import fields

    from agents.training.config import TrainConfig

    by_name = {f.name: f for f in fields(TrainConfig)}
    for name in names:
        f = by_name[name]
        kw = dict(f.metadata["argparse"])
        convert, check = kw.pop("type", str), f.metadata["check"]
        old_values = kw.pop("old_values", {})

        def parse(text: str, convert: Any = convert, check: Any = check) -> Any:
            try:
                value = convert(text)
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"must be {'an integer' if convert is int else 'a number'}, got {text!r}"
                ) from None
            if check is not None:
                try:
                    check(value)
                except ValueError as exc:
                    raise argparse.ArgumentTypeError(str(exc)) from None
            return value

        def named(text: str, flag: str = f"--{name.replace('_', '-')}", old: Any = old_values) -> Any:
            if text in old:  # a value renamed in this release: it works, and says so
                print(f"warning: {deprecation_text(f'{flag} {text}', f'{flag} {old[text]}')}", file=sys.stderr)
            return old.get(text, text)

        kind = named if "choices" in kw else parse  # argparse checks the choices, and names them in the usage line
        p.add_argument(f"--{name.replace('_', '-')}", type=kind, default=None, help=f.metadata["help"], **kw)


def add_shaping_args(p: Any) -> None:
    """``--reward-weights JSON``, ``--action-history K`` and ``--average-steps N`` of ``train`` and ``sweep`` (None
    when not given)."""
    import json

    from agents.training.config import TRAINING_REWARD_WEIGHTS
    from halfquad_gym.task import REWARD_WEIGHTS

    p.add_argument(
        "--reward-weights",
        metavar="JSON",
        help="reward shaping for training: a JSON object of the weights that differ from the task's (keys: "
        f"{', '.join(REWARD_WEIGHTS)}; see halfquad_gym.task.RewardWeights); default "
        f"{json.dumps(TRAINING_REWARD_WEIGHTS)}, while '{{}}' trains on the task's own reward. No score uses "
        "the reward",
    )
    add_config_flags(p, ["action_history", "average_steps"])
