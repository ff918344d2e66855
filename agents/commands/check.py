"""``halfquad check --hardware``: the wiring self-test, and the config every later ``--hardware`` command reads.

It runs :func:`halfquad_gym.wiring.check_wiring` on the Aero (or ``--simulated-card``),
prints what it read and found, and keeps the
:class:`~halfquad_gym.hardware.HardwareConfig` it found in the user folder
(:func:`~halfquad_gym.hardware.default_config_path`; ``--write-config FILE`` writes it
elsewhere), where ``run``, ``identify`` and ``eval`` read it with ``--hardware``.  It starts
from the flags and ``--hardware-config`` alone, never from the config it kept before.  A
fault exits 1 naming it and its fix, and writes no config.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from typing import Any

from agents.commands.args import (
    add_deprecated_alias,
    add_hardware_args,
    check_outputs,
    hardware_config,
    kept_config_path,
    make_card,
    seed_arg,
)

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add the ``check`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("check", help="wiring self-test of the Aero (--hardware): keeps its config")
    p.add_argument(
        "--write-config",
        default=None,
        metavar="FILE.json",
        help="where to write the hardware config (default: aero.json in the user folder, "
        "read by every --hardware command; simulated-aero.json with --simulated-card)",
    )
    add_deprecated_alias(p, "--out", "--write-config", "write_config", metavar="FILE.json")
    p.add_argument("--json", help="also write the full report as JSON")
    p.add_argument("--pulse-volts", type=float, default=3.0, help="the pulses' voltage, V, at most 3 (default 3)")
    p.add_argument(
        "--motor-signs",
        type=float,
        nargs=2,
        metavar=("S0", "S1"),
        help="each motor's sign (+1 or -1) to test instead of the config's, e.g. after a reversed-sign fault",
    )
    p.add_argument("--dt", type=float, default=0.02, help="control period whose timing is measured, s (default 0.02)")
    p.add_argument("--seed", type=seed_arg, default=0, help="--simulated-card: seed of its plant and noise")
    add_hardware_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``halfquad check``."""
    from halfquad_gym.hardware import HardwareUnavailable, card_error_text
    from halfquad_gym.wiring import check_wiring

    if not args.hardware:
        raise ValueError("check tests a device's wiring: add --hardware (and --simulated-card to try it without one)")
    out = args.write_config or str(kept_config_path(args))
    check_outputs({"--write-config": out, "--json": args.json, "--card-log": args.card_log})
    cfg = hardware_config(args, stored=False)
    if args.motor_signs:
        cfg = replace(cfg, motor_signs=tuple(float(s) for s in args.motor_signs))
    card = make_card(args, cfg)
    where = "the simulated card" if args.simulated_card else f"the Aero ({cfg.card}, board {cfg.board})"
    print(f"wiring check on {where}: pulses of at most {args.pulse_volts:g} V (Ctrl-C stops safely)", flush=True)
    try:
        report = check_wiring(
            cfg, card, dt=args.dt, pulse_voltage=args.pulse_volts, progress=lambda line: print(f"  {line}", flush=True)
        )
    except Exception as exc:  # a card error (HILError) during the check: the plant left 0 V, amplifiers off
        if isinstance(exc, (ValueError, HardwareUnavailable)):
            raise
        print(f"halfquad check: stopped by {card_error_text(exc)}; outputs at 0 V, amplifiers off", file=sys.stderr)
        return 3
    print(report.table())
    if args.json:
        from halfquad_gym.fileio import atomic_write_text

        atomic_write_text(args.json, json.dumps(report.to_dict(), indent=2, default=float))
        print(f"wrote {args.json}")
    if not report.ok or report.config is None:
        print(f"halfquad check: {len(report.faults)} fault(s); no config written:", file=sys.stderr)
        for f in report.faults:
            print(f"  {f}", file=sys.stderr)
        return 1
    report.config.save(out, check=report.to_dict())
    c = report.config
    src = (
        f"gyro {c.gyro_channel} (sign {c.gyro_sign:+g})"
        if c.rate_source == "gyro"
        else f"the encoder velocity {c.velocity_channel}"
    )
    if args.write_config:
        print(f"wrote {out}: the yaw rate from {src}; give --hardware-config {out} to every --hardware command")
    else:
        which = (
            "--hardware --simulated-card command"
            if args.simulated_card
            else "--hardware --card qlabs command"
            if args.card == "qlabs"
            else "--hardware command on the device"
        )
        print(f"wrote {out}: the yaw rate from {src}; every {which} reads it")
    return 0
