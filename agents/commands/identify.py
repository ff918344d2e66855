"""``halfquad identify``: the lab's identification experiments and the lab calibration."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from typing import Any

import numpy as np

from agents.commands.args import (
    add_bootstrap_arg,
    add_deprecated_alias,
    add_hardware_args,
    add_profile_arg,
    check_outputs,
    hardware_config,
    make_card,
    seed_arg,
)
from halfquad_gym.fileio import atomic_write_text, to_json
from halfquad_gym.identify import EXPERIMENTS as IDENTIFICATION
from halfquad_gym.params import get_profile

__all__ = ["add_parser", "run", "EXPERIMENT_CHOICES"]

#: the experiments of :mod:`halfquad_gym.identify`, the calibration, and all identification experiments
#: what ``--experiment`` takes: the identification experiments, the lab fit, and all of them
EXPERIMENT_CHOICES = (*IDENTIFICATION, "calibrate", "all")


def add_parser(sub: Any) -> None:
    """Add the ``identify`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("identify", help="identify Dy, Kyp and friction (simulator, CSV or device); calibrate lab")
    p.add_argument(
        "--experiment",
        required=True,
        choices=EXPERIMENT_CHOICES,
        help="all = free-decay, step and friction (not calibrate, which fits the guide's published run)",
    )
    add_profile_arg(p, ": the simulator without --traces or --hardware, and the fields --save-profile keeps")
    p.add_argument(
        "--traces",
        nargs="+",
        metavar="FILE.csv",
        help="recorded trace(s) in the documented CSV format instead of the simulator",
    )
    add_deprecated_alias(p, "--csv", "--traces", "traces", nargs="+", metavar="FILE.csv")
    p.add_argument(
        "--yaw-unit",
        choices=["rad", "deg"],
        default="rad",
        help="--traces: unit of the yaw (and gyro, reference) columns (default rad)",
    )
    p.add_argument("--json", help="write the estimates as JSON")
    p.add_argument("--plot", help="write the experiment's traces (and, with --traces, the simulated overlay) as PNG")
    p.add_argument(
        "--seed",
        type=seed_arg,
        default=0,
        help="seed of the simulated experiments' noise and of the bootstrap (default 0)",
    )
    p.add_argument(
        "--mode",
        default="friction",
        choices=["friction", "full"],
        help="calibrate: friction only (the lab profile) or with rotor lag and thrust roll-off",
    )
    p.add_argument("--verbose", action="store_true", help="calibrate: print every evaluation of the fit")
    p.add_argument("--traces-out", metavar="DIR", help="write every recorded or simulated trace as CSV into DIR")
    add_deprecated_alias(p, "--csv-out", "--traces-out", "traces_out", metavar="DIR")
    p.add_argument(
        "--save-profile",
        metavar="FILE.json",
        help="write the identified plant as a profile file (the other fields kept from --profile), with the "
        "bootstrap's intervals: train --profile FILE.json then randomises every identified field within them",
    )
    add_bootstrap_arg(
        p, "confidence intervals of the identified fields from N bootstrap replicates (default 100; 0: none)"
    )
    p.add_argument("--level", type=float, default=0.95, help="the intervals' confidence level (default 0.95)")
    p.add_argument(
        "--programs",
        choices=("sized", "short", "guide"),
        default="sized",
        help="sized (default): a probe, then every program sized on what the Aero showed, within 65 %% of the "
        "rate trip (halfquad_gym.excitation); short: the same without the staircase's steady levels (the Coulomb "
        "friction from the steps, as on an Aero 2; 100 s less on an Aero 1); guide: the lab guide's own programs "
        "(24 V pulse for 3 s, 20/12/6 V steps, the staircase to 13 V), which an Aero 1 takes and an Aero 2 does not",
    )
    add_hardware_args(p)
    p.set_defaults(func=run)


def programs(kind: str, dt: float = 0.002) -> list[tuple[str, np.ndarray, float]]:
    """The guide's excitation programs of an experiment, unsized: ``(name, voltages, dt)``.

    ``identify`` runs them sized to the Aero at hand (:func:`_record_sized`,
    :mod:`halfquad_gym.excitation`); on the guide's Aero its steps and staircase are these.
    """
    from halfquad_gym import excitation
    from halfquad_gym.excitation import STEP_VOLTS

    if kind == "free-decay":
        return [("free-decay", excitation.free_decay_input(dt), dt)]
    if kind == "step":
        return [(f"step_{v:g}V", excitation.step_input(dt, v), dt) for v in STEP_VOLTS]
    if kind == "friction":
        u = excitation.friction_input(0.01)
        return [("friction_up", u, 0.01), ("friction_down", -u, 0.01)]
    raise ValueError(f"unknown experiment {kind!r}; allowed: {list(IDENTIFICATION)}")


def _play(args: argparse.Namespace, name: str, u: np.ndarray, dt: float, plant: Any, seed: int) -> Any:
    """One program: recorded on the device (``plant``) or simulated, and saved under --traces-out."""
    from halfquad_gym import recording

    if plant is not None:
        print(f"  recording {name} ({u.size * dt:g} s)", flush=True)
        tr = recording.record(plant, u, dt)
    else:
        tr = recording.simulate(u, profile=args.profile, dt=dt, seed=seed)
    if args.traces_out:
        from pathlib import Path

        from halfquad_gym.traces import save_csv

        save_csv(tr, Path(args.traces_out) / f"{name}.csv")
    return tr


def _record_sized(args: argparse.Namespace, kinds: list[str], plant: Any, base: Any, max_rate_deg: float) -> dict:
    """Every chosen experiment, its programs sized on what the Aero showed so far (:mod:`halfquad_gym.excitation`).

    A probe first; then the experiments in the lab's order, each sized on the plant the
    ones before it identified, so that none leaves the rate budget.
    """
    from halfquad_gym import excitation as ex
    from halfquad_gym import identify as ident

    budget = math.radians(max_rate_deg) * ex.RATE_BUDGET_FRACTION
    probe = _play(args, "probe", ex.probe_input(), 0.002, plant, args.seed + 99)
    known, decel = ex.probe_plant(probe, base)
    peak = math.degrees(float(np.max(np.abs(probe.rate()))))
    print(
        f"  probe: {ex.PROBE[0]:g} V for {ex.PROBE[2]:g} s turned the yaw at up to {peak:.0f} deg/s; every "
        f"program is sized to stay under {math.degrees(budget):.0f} deg/s ({ex.RATE_BUDGET_FRACTION:.0%} of "
        f"max_rate_deg={max_rate_deg:g})",
        flush=True,
    )
    traces: dict[str, list] = {}
    stick = 0.0  # the Coulomb friction as a voltage, once the free decay has shown it
    # an experiment that is not run leaves the profile's values for the ones after it, as the fits do
    assumed = {
        "free-decay": {"Dy": base.Dy, "coulomb_friction": base.coulomb_friction},
        "step": {"Kyp": base.Kyp, "coulomb_friction_step": base.coulomb_friction},
    }
    for kind in ident.EXPERIMENTS:
        thrust = None
        if kind in kinds:
            progs = ex.sized_programs(
                kind, known, budget, decel, friction_volts=stick, steady_levels=args.programs != "short"
            )
            traces[kind] = [_play(args, name, u, dt, plant, args.seed + i) for i, (name, u, dt) in enumerate(progs)]
            fit = ident.fit_all(traces, base)[kind]
            if kind == "free-decay":
                thrust = ex.pulse_thrust(traces[kind][0], fit, base.Jy)
        elif kind in assumed:
            fit = assumed[kind]
            thrust = 2.0 * abs(base.Kyp) / base.Jy if kind == "free-decay" else None
        else:
            continue
        known = ex.known_after(kind, known, fit, thrust)
        if thrust is not None:
            stick = ex.coulomb_volts(fit, base.Jy, thrust)
    return traces


def run(args: argparse.Namespace) -> int:
    """``halfquad identify``: run the chosen experiments and print the estimates."""
    from agents.commands.calibrate import calibrate
    from halfquad_gym import identify as ident

    truth = get_profile(args.profile).nominal
    if args.hardware and args.traces:
        raise ValueError("--hardware records the experiments; --traces reads recorded ones: give one of them")
    if args.experiment == "calibrate" and (args.traces or args.hardware):
        raise ValueError("--experiment calibrate fits the guide's published run; it takes no --traces or --hardware")
    if args.bootstrap != 0 and args.bootstrap < 10:
        raise ValueError(f"--bootstrap {args.bootstrap}: give at least 10 replicates, or 0 for no intervals")
    if not 0.0 < args.level < 1.0:
        raise ValueError(f"--level {args.level}: the confidence level must lie in (0, 1), e.g. 0.95")
    check_outputs(
        {"--json": args.json, "--plot": args.plot, "--save-profile": args.save_profile, "--card-log": args.card_log},
        dirs={"--traces-out": args.traces_out},
    )
    cfg = hardware_config(args)
    card = make_card(args, cfg)
    measured = bool(args.traces or args.hardware)
    results: dict[str, dict] = {}
    kinds = list(IDENTIFICATION) if args.experiment == "all" else [args.experiment]
    if args.experiment == "calibrate":
        print(f"calibrating ({args.mode}) to the guide's hardware run (Fig. 3.6): e_ss 3.3 deg, t_p 1.9 s, PO 0 %")
        p, rec = calibrate(mode=args.mode, verbose=args.verbose, progress=True)
        fitted = {k: getattr(p, k) for k in ("coulomb_friction", "static_friction", "thrust_rolloff", "thrust_lag")}
        print("fitted:", ", ".join(f"{k} = {v:.5g}" for k, v in fitted.items()))
        print(
            f"PD lab_square: t_p = {rec['peak_time_s']:.2f} s, PO = {rec['overshoot_pct']:.2f} %, "
            f"e_ss = {rec['steady_state_error_deg']:.2f} deg (final {rec['final_value_deg']:.2f} deg), "
            f"saturated {rec['saturated_time_s']:.2f} s"
        )
        from halfquad_gym.excitation import guide_free_decay

        decay = guide_free_decay(p)
        mu = ident.GUIDE_FREE_DECAY_TAU[0]
        print(f"the guide's free-decay test on this plant: 37 % time {decay['tau_guide']:.2f} s (guide: {mu:.2f} s)")
        results["calibrate"] = {"params": fitted, "lab_square": rec, "guide_free_decay": decay}
        kinds = []
    traces: dict[str, list] = {}
    plant = None
    try:
        if args.hardware and kinds:
            from halfquad_gym.hardware import HardwarePlant

            where = "the simulated card" if args.simulated_card else f"the Aero ({cfg.card}, board {cfg.board})"
            print(f"recording on {where} at {cfg.sample_rate:g} Hz (Ctrl-C stops safely)", flush=True)
            plant = HardwarePlant(1.0 / cfg.sample_rate, cfg, card=card, params=truth)
        if args.traces:
            traces = {kind: [ident.load_csv(f, yaw_unit=args.yaw_unit) for f in args.traces] for kind in kinds}
        elif kinds and args.programs == "guide":
            traces = {
                kind: [_play(args, name, u, dt, plant, args.seed + i) for i, (name, u, dt) in enumerate(programs(kind))]
                for kind in kinds
            }
        elif kinds:
            traces = _record_sized(args, kinds, plant, truth, cfg.max_rate_deg)
    except Exception as exc:
        from halfquad_gym.hardware import HardwareUnavailable, HomingError, SafetyTrip, card_error_text

        if not args.hardware or isinstance(exc, (ValueError, HardwareUnavailable)):
            raise
        if plant is not None:
            plant.close()
        if isinstance(exc, SafetyTrip):  # its message says what the outputs are (or that the card refused)
            print(f"halfquad identify: stopped by a {exc}", file=sys.stderr)
        else:
            what = str(exc) if isinstance(exc, HomingError) else f"by {card_error_text(exc)}"
            print(f"halfquad identify: stopped {what}; outputs at 0 V, amplifiers off", file=sys.stderr)
        return 3
    finally:
        if plant is not None:
            plant.close()
    fits = ident.fit_all(traces, truth)
    for kind, r in fits.items():
        _print_fit(kind, r, truth, measured)
    results.update(fits)
    recorded = [tr for per in traces.values() for tr in per]
    if any(tr.velocity is not None for tr in recorded):
        results["encoder_velocity"] = _print_velocity(recorded, truth)
    intervals = None
    if fits and args.bootstrap:
        results["bootstrap"] = boot = _bootstrap(traces, truth, fits, args)
        intervals = {f: (d["lo"], d["hi"]) for f, d in boot["fields"].items()}
    if args.save_profile:
        if args.hardware:
            source = f"a simulated card ({args.card_profile})" if args.simulated_card else "the device"
        else:
            source = "CSV" if args.traces else f"the simulator ({args.profile})"
        note = ""
        if intervals is not None:
            reps = results["bootstrap"]["replicates"]
            note = (
                f"{100 * args.level:g} % basic bootstrap intervals, {reps} replicates (halfquad identify): "
                "train on this file draws each field within its interval"
            )
        _save_profile(args.save_profile, truth, results, args.profile, source, intervals, note)
        print(f"wrote {args.save_profile}" + (" (a randomised profile: the fields' intervals)" if intervals else ""))
    if args.json:
        atomic_write_text(args.json, to_json(results))
        print(f"wrote {args.json}")
    if args.plot and traces:
        _plot(traces, args, fitted_params(truth, results)[0])
        print(f"wrote {args.plot}")
    return 0


def _print_fit(kind: str, r: dict, truth: Any, measured: bool) -> None:
    """One experiment's estimates (beside the simulator's true values when it was simulated)."""
    print(f"{kind}:")
    for k, v in r.items():
        true = getattr(truth, k, None) if not measured else None
        extra = f"   (simulator: {true:.5g}, error {100 * (v - true) / true:+.2f} %)" if true else ""
        print(f"  {k:28s} {v: .6g}{extra}")


def _print_velocity(traces: list, truth: Any) -> dict:
    """The window of the card's encoder velocity (the rate a controller reads), as the recordings show it."""
    from halfquad_gym import identify as ident

    est = ident.velocity_window(traces, truth.encoder_resolution)
    if est is None:
        print(
            "encoder velocity: its readings are not whole counts over a window; a profile saved from here "
            "models the rate as the gyro's (velocity_window 0)"
        )
        return {"velocity_window": 0.0}
    print(
        f"encoder velocity: a count difference over {1000 * est['velocity_window']:.1f} ms (readings in steps of "
        f"{est['quantum']:.4f} rad/s, {est['readings']} nonzero); the profile's rate sensor reads it"
    )
    return est


def _bootstrap(traces: dict, truth: Any, fits: dict, args: argparse.Namespace) -> dict:
    """The identified fields' bootstrap intervals, printed as a table (with a warning on model mismatch)."""

    n = args.bootstrap

    live = sys.stdout.isatty()

    def progress(done: int, total: int) -> None:
        if done == total or (live and done % max(1, total // 20) == 0):
            print(f"\r  {done}/{total} replicates fitted", end="\n" if done == total else "", flush=True)

    print(f"bootstrap ({n} replicates of every experiment on the identified plant, {100 * args.level:g} % intervals):")
    from halfquad_gym.bootstrap import bootstrap

    boot = bootstrap(traces, truth, fits, n=n, level=args.level, seed=args.seed, progress=progress)
    print(f"  {'field':18s} {'value':>12s}   {'interval':^27s}  {'half width':>10s}")
    for f, d in boot["fields"].items():
        v, lo, hi = d["value"], d["lo"], d["hi"]
        half = f"{100 * (hi - lo) / 2 / abs(v):9.2f} %" if v and hi < float("inf") else "        -"
        print(f"  {f:18s} {v: 12.5g}   [{lo: 11.5g}, {hi: 11.5g}]  {half}")
    if boot["failed"]:
        print(f"  {boot['failed']} of {n} replicates could not be fitted and were left out")
    ratios = ", ".join(f"{kind} {r:.2f}" for kind, r in boot["residual_ratio"].items())
    print(f"  residual_ratio (recordings against the identified plant, over noise alone; about 1 is right): {ratios}")
    for kind in boot["model_mismatch"]:
        ratio = boot["residual_ratio"][kind]
        print(
            f"  warning: the {kind} recordings leave {ratio:.1f}x the residual that noise alone leaves on the "
            "identified plant: the model misses part of this Aero, and the intervals are too narrow"
        )
    return boot


def fitted_params(base: Any, results: dict, source: str = "the simulator") -> tuple[Any, dict[str, str]]:
    """The identified plant (:func:`~halfquad_gym.identify.fitted_plant`) and the sources of its fields."""
    import datetime

    from halfquad_gym.identify import estimated_fields, fitted_plant

    day = datetime.date.today().isoformat()
    sources = {
        fld: f"identified: halfquad identify --experiment {kind}, on {source}, {day}"
        for fld, (kind, key) in estimated_fields(results).items()
    }
    plant = fitted_plant(base, results)
    if "encoder_velocity" in results:  # the rate a controller reads on that device
        plant = replace(plant, velocity_window=float(results["encoder_velocity"]["velocity_window"]))
        sources["velocity_window"] = f"identified: its encoder velocity's readings (halfquad identify), {source}, {day}"
    return plant, sources


def _save_profile(
    path: str, base: Any, results: dict, base_name: str, source: str, intervals: dict | None = None, note: str = ""
) -> None:
    """A profile file: the identified fields from ``results`` (with their intervals), the others kept from ``base``."""
    params, sources = fitted_params(base, results, source)
    if not sources:
        raise ValueError("no experiment identified a field; run free-decay, step or friction (or all)")
    described = get_profile(base_name).describe()  # the profile's own sources (e.g. aero2's), base is its nominal
    kept = {f: f"kept from '{base_name}': {d['source']}" for f, d in described.items() if f not in sources}
    params.save(path, sources={**kept, **sources}, intervals=intervals, interval_note=note)


def _plot(traces: dict, args: argparse.Namespace, fitted: Any) -> None:
    """Each experiment's measured rates, one line per run labelled by its voltage, and the fitted model's."""
    import matplotlib

    from halfquad_gym import recording

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from halfquad_gym.fileio import atomic_path

    fig, axes = plt.subplots(len(traces), 1, figsize=(8.5, 3.4 * len(traces)), squeeze=False)
    for ax, (kind, trs) in zip(axes[:, 0], traces.items(), strict=True):
        for j, tr in enumerate(trs):
            volts = float(tr.voltage[np.argmax(np.abs(tr.voltage))])
            (line,) = ax.plot(tr.t, tr.rate(), lw=1.0, label=f"{volts:+g} V: recorded (rad/s)")
            dt = float(np.median(np.diff(tr.t)))
            sim = recording.simulate(tr.voltage[:-1], params=fitted, dt=dt, seed=args.seed + j)
            ax.plot(sim.t, sim.rate(), ls="--", lw=1.2, color=line.get_color(), label=f"{volts:+g} V: fitted model")
        ax.set_title(f"{kind}: recorded, and the identified plant's answer to the same voltages")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("yaw rate (rad/s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_path(args.plot, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
