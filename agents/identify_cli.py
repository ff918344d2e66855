"""``halfquad identify``: the lab's identification experiments and the lab calibration."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from halfquad_gym.fileio import atomic_write_text
from halfquad_gym.identify import EXPERIMENTS as IDENTIFICATION
from halfquad_gym.params import PROFILES, get_profile

__all__ = ["add_parser", "run", "EXPERIMENTS"]

#: the experiments of :mod:`halfquad_gym.identify`, the calibration, and all identification experiments
EXPERIMENTS = (*IDENTIFICATION, "calibrate", "all")


def add_parser(sub: Any) -> None:
    """Add the ``identify`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("identify", help="identify Dy, Kyp and friction; calibrate the lab profile")
    p.add_argument("--experiment", required=True, choices=EXPERIMENTS)
    p.add_argument("--profile", default="lab", choices=sorted(PROFILES), help="simulator profile (without --csv)")
    p.add_argument("--csv", nargs="+", help="recorded trace(s) in the documented CSV format instead of the simulator")
    p.add_argument("--json", help="write the estimates as JSON")
    p.add_argument("--plot", help="write the experiment's traces (and, with --csv, the simulated overlay) as PNG")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mode",
        default="friction",
        choices=["friction", "full"],
        help="calibrate: friction only (the lab profile) or with rotor lag and thrust roll-off",
    )
    p.add_argument("--verbose", action="store_true", help="calibrate: print every evaluation of the fit")
    p.set_defaults(func=run)


def _traces(args: argparse.Namespace, kind: str, dt: float = 0.002) -> list:
    from halfquad_gym import identify as ident

    if args.csv:
        return [ident.load_csv(f) for f in args.csv]
    p = get_profile(args.profile).nominal
    seed = args.seed
    if kind == "free-decay":
        return [ident.simulate(ident.free_decay_input(dt), params=p, profile=args.profile, dt=dt, seed=seed)]
    if kind == "step":
        return [
            ident.simulate(ident.step_input(dt, v), params=p, profile=args.profile, dt=dt, seed=seed + i)
            for i, v in enumerate((20.0, 12.0, 6.0))
        ]
    if kind == "friction":
        u = ident.friction_input(0.01)
        return [
            ident.simulate(s * u, params=p, profile=args.profile, dt=0.01, seed=seed + i)
            for i, s in enumerate((1.0, -1.0))
        ]
    raise ValueError(kind)


def run(args: argparse.Namespace) -> int:
    """``halfquad identify``: run the chosen experiments and print the estimates."""
    from halfquad_gym import identify as ident

    from .calibrate import calibrate

    truth = get_profile(args.profile).nominal
    Jy = truth.Jy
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
        decay = ident.guide_free_decay(p)
        mu = ident.GUIDE_FREE_DECAY_TAU[0]
        print(f"the guide's free-decay test on this plant: 37 % time {decay['tau_guide']:.2f} s (guide: {mu:.2f} s)")
        results["calibrate"] = {"params": fitted, "lab_square": rec, "guide_free_decay": decay}
        kinds = []
    traces = {}
    Dy = truth.Dy
    Kyp = truth.Kyp
    for kind in kinds:
        tr = _traces(args, kind)
        traces[kind] = tr
        if kind == "free-decay":
            r = ident.identify_free_decay(tr[0], Jy)
            Dy = r["Dy"]
        elif kind == "step":
            r = ident.identify_step(tr, Jy, Dy)
            Kyp = r["Kyp"]
        else:
            r = ident.identify_friction(tr, Jy, Dy, Kyp)
        results[kind] = r
        print(f"{kind}:")
        for k, v in r.items():
            true = getattr(truth, k, None) if not args.csv else None
            extra = f"   (simulator: {true:.5g}, error {100 * (v - true) / true:+.2f} %)" if true else ""
            print(f"  {k:28s} {v: .6g}{extra}")
    if args.json:
        atomic_write_text(args.json, json.dumps(results, indent=2, default=float))
        print(f"wrote {args.json}")
    if args.plot and traces:
        _plot(traces, args)
        print(f"wrote {args.plot}")
    return 0


def _plot(traces: dict, args: argparse.Namespace) -> None:
    import matplotlib

    from halfquad_gym import identify as ident

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from halfquad_gym.fileio import atomic_path

    fig, axes = plt.subplots(len(traces), 1, figsize=(8, 3.2 * len(traces)), squeeze=False)
    for ax, (kind, trs) in zip(axes[:, 0], traces.items(), strict=True):
        for tr in trs:
            ax.plot(tr.t, tr.rate(), lw=1.0, label="measured rate")
            if args.csv:  # the simulator's answer to the same voltages
                dt = float(np.median(np.diff(tr.t)))
                sim = ident.simulate(tr.voltage[:-1], profile=args.profile, dt=dt, seed=args.seed)
                ax.plot(sim.t, sim.rate(), "--", lw=1.0, label="simulated")
        ax.set_title(kind)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("yaw rate (rad/s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(args.plot, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
