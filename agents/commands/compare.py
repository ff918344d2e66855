"""``halfquad compare``: several policies through the same suites, one table, figures to look at.

By default it runs the ``lab`` suite, the protocol.  ``--extended`` adds the ``disturbance`` and
``tracking`` suites, the ratio of each peak time to the time-optimal limit and each
policy's compute time per control step: the comparison of Schafer et al. (2024) on an
Aero 2 (rise, settling and peak time, overshoot, steady-state error, compute), with the
physical limit beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.commands.args import (
    SEED_HELP,
    add_deprecated_alias,
    add_profile_arg,
    check_outputs,
    positive_float,
    seed_arg,
)
from agents.policies.loading import POLICY_HELP
from halfquad_gym.benchmark import Policy, Scorecard, run_protocol, run_suite
from halfquad_gym.deprecation import renamed
from halfquad_gym.fileio import atomic_write_text, to_json
from halfquad_gym.metrics import spec_text
from halfquad_gym.params import get_profile
from halfquad_gym.plots import plot_limit_ratio, plot_overlay, plot_suite

__all__ = ["add_parser", "compare", "summary_table", "comparison_table", "compute_time"]
#: what ``compare --out`` writes; a rerun removes the ones it does not write again
COMPARE_FILES = ("scorecard.md", "compare.json", "compare.png", "limit_ratio.png", "disturbance.png", "tracking.png")


def summary_table(cards: list[Scorecard]) -> str:
    """Markdown: one row per policy with its lab_square metrics and pass counts."""
    lines = [
        "| policy | profile | lab_square t_p (s) | PO (%) | e_ss (deg) | t_sat (s) | tests passed | mean IAE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in cards:
        r = next(x for x in c.records if x["test"] == "lab_square")
        s = c.summary()
        lines.append(
            f"| {c.policy} | {c.profile} | {r['peak_time_s']:.2f} | {spec_text('overshoot_pct', r['overshoot_pct'])} | "
            f"{r['steady_state_error_deg']:.2f} | {r['saturated_time_s']:.2f} | {s['passed']}/{s['tests']} | "
            f"{s['mean_iae']:.3f} |"
        )
    return "\n".join(lines)


class _Timed:
    """A policy whose every ``predict`` call is timed."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.times: list[float] = []

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        t0 = time.perf_counter()
        out = self.policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        self.times.append(time.perf_counter() - t0)
        return out


def compute_time(policy: Policy, dt: float, profile: str = "lab") -> dict[str, float]:
    """Wall time of one control step, as a real-time loop calls it: ``predict`` on one observation.

    The protocol's ``lab_square`` test through a single environment (1000 calls at 50 Hz).

    Returns
    -------
    dict
        ``median_ms`` and ``max_ms`` per call, and ``period_ms`` (the control period).
    """
    import gymnasium as gym

    from halfquad_gym.benchmark import run_episode

    timed = _Timed(policy)
    env = gym.make("HalfQuadYaw-v1", profile=profile, dt=dt, schedule="lab_square")
    try:
        run_episode(timed, env, seed=0, name="timing")
    finally:
        env.close()
    t = np.array(timed.times[1:]) * 1e3  # the first call builds solvers and caches
    return {"median_ms": float(np.median(t)), "max_ms": float(t.max()), "period_ms": dt * 1e3}


def _median(records: list[dict[str, Any]], key: str, kind: str = "step") -> float:
    keep = [r[key] for r in records if _kind(r) == kind and math.isfinite(r.get(key, math.nan))]
    return float(np.median(keep)) if keep else math.nan


def _kind(r: dict[str, Any]) -> str:
    return "reject" if "recovery_time_s" in r else ("track" if "lag_s" in r else "step")


def _fmt(x: float, digits: int = 2) -> str:
    return "inf" if x == math.inf else ("-" if not math.isfinite(x) else f"{x:.{digits}f}")


def comparison_table(rows: list[dict[str, Any]], extended: bool) -> str:
    """The comparison as markdown, two tables of one row per policy (see :func:`compare`): the lab's specs and
    the step's times, then the compute time (and, ``extended``, the disturbance and tracking suites).  Two
    narrow tables, so that each fits a page's column."""
    head = [
        "controller",
        "lab specs",
        "rise (s)",
        "settling (s)",
        "t_p (s)",
        "t_p/t*",
        "PO (%)",
        "e_ss (deg)",
        "mean IAE (rad s)",
    ]
    more = [
        "controller",
        *(["disturbance", "max dev. (deg)", "tracking rms (deg)", "lag (s)"] if extended else []),
        "compute (ms/step)",
    ]
    first, second = [_head(head)], [_head(more)]
    for r in rows:
        cells = [
            r["policy"],
            r["protocol"],
            _fmt(r["rise_time_s"]),
            _fmt(r["settling_time_s"]),
            _fmt(r["peak_time_s"]),
            _fmt(r["peak_time_ratio"]),
            spec_text("overshoot_pct", r["overshoot_pct"]),
            _fmt(r["steady_state_error_deg"]),
            _fmt(r["mean_iae"], 3),
        ]
        first.append("| " + " | ".join(cells) + " |")
        cells = [r["policy"]]
        if extended:
            cells += [
                r["disturbance"],
                _fmt(r["max_deviation_deg"]),
                _fmt(r["tracking_rms_deg"]),
                _fmt(r["tracking_lag_s"], 3),
            ]
        cells.append(f"{r['compute_median_ms']:.3f} (max {r['compute_max_ms']:.2f})")
        second.append("| " + " | ".join(cells) + " |")
    return "\n\n".join("\n".join(t) for t in (first, second))


def _head(names: list[str]) -> str:
    return "| " + " | ".join(names) + " |\n|" + "---|" * len(names)


def _row(name: str, cards: dict[str, Scorecard], timing: dict[str, float], stats: dict[str, Any] | None) -> dict:
    lab = cards["protocol"].records
    s = cards["protocol"].summary()
    row: dict[str, Any] = {"policy": name, "protocol": f"{s['passed']}/{s['tests']}", "mean_iae": s["mean_iae"]}
    for key in (
        "rise_time_s",
        "settling_time_s",
        "peak_time_s",
        "peak_time_ratio",
        "overshoot_pct",
        "steady_state_error_deg",
    ):
        row[key] = _median(lab, key)
    if "disturbance" in cards:
        d = cards["disturbance"]
        row["disturbance"] = f"{d.n_passed}/{len(d.records)}"
        row["max_deviation_deg"] = max(r["max_deviation_deg"] for r in d.records)
        tr = cards["tracking"].records
        row["tracking"] = f"{cards['tracking'].n_passed}/{len(tr)}"
        row["tracking_rms_deg"] = _median(tr, "rms_error_deg", "track")
        row["tracking_lag_s"] = _median(tr, "lag_s", "track")
    row["compute_median_ms"], row["compute_max_ms"] = timing["median_ms"], timing["max_ms"]
    if stats is not None:
        row["solver"] = {k: v for k, v in stats.items() if k != "solve_times"}
    return row


def compare(
    policies: list[str],
    profile: str = "lab",
    out: str | Path = ".",
    seed: int = 0,
    dt: float | None = None,
    extended: bool = False,
    suite: str | None = None,
) -> list[Scorecard]:
    """Score ``policies`` on ``profile`` and write the comparison to ``out``.

    Writes ``scorecard.md`` (the comparison table, then every scorecard), ``compare.json``
    (the rows of the table and every scorecard's records) and ``compare.png`` (the
    ``lab_square`` responses overlaid); with ``extended`` also
    ``limit_ratio.png`` (peak time over the time-optimal limit, per step test),
    ``disturbance.png`` and ``tracking.png`` (every test of those suites).  In the table,
    times and errors are medians over the step tests (and plants), the IAE the mean over the
    protocol's tests (as the scorecard's summary), ``max dev.`` the largest
    deviation of any disturbance test, tracking figures medians over its tests; ``compute`` is the
    median (and worst) wall time of one ``predict`` call on one observation.

    Returns
    -------
    list of Scorecard
        Every scorecard, in the order of ``policies`` (the protocol, then disturbance and tracking).
    """
    from agents.policies.loading import load_policy

    if suite is not None:  # the name before "suite" meant only a set of tests
        renamed("compare(suite=)", 'extended=(suite == "extended")', suite)
        if suite not in ("lab", "extended"):
            raise ValueError(f"unknown suite {suite!r}; allowed: ['lab', 'extended']")
        extended = suite == "extended"
    out = Path(out)
    nominal = get_profile(profile).nominal
    rows: list[dict[str, Any]] = []
    every: list[Scorecard] = []
    details: list[str] = []  # each scorecard's table under a heading that names its suite
    by_suite: dict[str, list[Scorecard]] = {"protocol": [], "disturbance": [], "tracking": []}
    # every policy is built before any is scored, so a missing extra or a bad file fails at once
    loaded = [load_policy(spec, dt=dt, params=nominal) for spec in policies]
    for spec, (policy, pdt) in zip(policies, loaded, strict=True):
        name = Path(spec).parent.name + "/" + Path(spec).name if spec.endswith((".zip", ".npz")) else spec
        cards = {"protocol": run_protocol(policy, profile=profile, dt=pdt, seed=seed, name=name)}
        if extended:
            for s in ("disturbance", "tracking"):
                cards[s] = run_suite(policy, s, profile=profile, dt=pdt, seed=seed, name=name)
        stats = getattr(policy, "stats", None)
        stats = dict(stats) if isinstance(stats, dict) else None
        timing = compute_time(load_policy(spec, dt=dt, params=nominal)[0], pdt, profile=profile)
        rows.append(_row(name, cards, timing, stats))
        for s, c in cards.items():
            by_suite[s].append(c)
            every.append(c)
            details.append(c.to_markdown(suite=s))
        print(f"scored {name}", flush=True)
    table = comparison_table(rows, extended)
    notes = [
        f"- {r['policy']}: {r['solver']['solves']} QP solves over {r['solver']['steps']} planned steps, "
        f"{r['solver']['fallbacks']} fallbacks"
        for r in rows
        if "solver" in r
    ]
    print(table)
    for n in notes:
        print(n)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "scorecard.md", "\n".join([table, "", *notes, "", "\n\n".join(details), ""]))
    data = {
        "extended": extended,
        "profile": profile,
        "rows": rows,
        "scorecards": [json.loads(c.to_json()) for c in every],
    }
    atomic_write_text(out / "compare.json", to_json(data))
    written = [out / "scorecard.md", out / "compare.json", out / "compare.png"]
    plot_overlay(by_suite["protocol"], out / "compare.png")
    if extended:
        plot_limit_ratio(by_suite["protocol"], out / "limit_ratio.png")
        plot_suite(by_suite["disturbance"], out / "disturbance.png")
        plot_suite(by_suite["tracking"], out / "tracking.png")
        written += [out / "limit_ratio.png", out / "disturbance.png", out / "tracking.png"]
    for stale in sorted(set(COMPARE_FILES) - {p.name for p in written}):  # a previous run's, not this one's
        (out / stale).unlink(missing_ok=True)
    print("wrote " + ", ".join(str(p) for p in written))
    return every


def add_parser(sub: Any) -> None:
    """Add the ``compare`` subcommand to the ``halfquad`` parser."""
    c = sub.add_parser("compare", help="score several policies and overlay their step responses")
    c.add_argument(
        "--policies",
        nargs="+",
        required=True,
        metavar="POLICY",
        help=f"the policies to score, each one of: {POLICY_HELP}",
    )
    add_profile_arg(c)
    c.add_argument("--dt", type=positive_float, help="control period of the baselines, s (default 0.02)")
    c.add_argument("--seed", type=seed_arg, default=0, help=SEED_HELP)
    c.add_argument("--out", required=True, help="directory for scorecard.md, compare.json and the figures")
    c.add_argument(
        "--extended",
        action="store_true",
        help="also the disturbance and tracking suites, t_p over the time-optimal limit and compute time "
        "(default: the protocol alone)",
    )
    add_deprecated_alias(c, "--suite", "--extended", "extended", values={"lab": False, "extended": True})
    c.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_outputs(dirs={"--out": args.out})
    compare(args.policies, profile=args.profile, out=args.out, seed=args.seed, dt=args.dt, extended=args.extended)
    return 0
