"""``halfquad report``: several training runs (seeds, algorithms) aggregated the way the RL literature asks.

After Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021),
per algorithm and engine:

* the per-seed pass counts of each run's best model (picked on validation) and of its
  **final** model, both scored again with the protocol on the run's own training
  profile, so runs from other code versions are compared on today's code;
* the interquartile mean (IQM) of their mean IAE, with 95 % bootstrap intervals
  (``scipy.stats.bootstrap`` over seeds);
* stability: the mean pass count of each run's last :data:`LAST_K` periodic evaluations;
* the IQM time to spec (the first evaluation passing every test) and to a *stable*
  spec (the first after which the last 5 all pass);
* a performance profile: the fraction of seeds whose final model passes at least k
  tests, for every k;
* where each run stopped at spec (:class:`~agents.training.evaluations.StopRule`), or
  that it trained to its budget.

``report.png`` shows the spread and the profile; ``curves.png`` every seed's training
curve (pass count per evaluation) with the median and the interquartile band.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.commands.args import check_outputs
from agents.training.evaluations import stop_of
from halfquad_gym.fileio import atomic_path, atomic_write_text

__all__ = ["RunResult", "collect", "aggregate", "iqm", "write", "add_parser", "run"]


@dataclass
class RunResult:
    """One run: its algorithm (``ppo (jax)`` for the JAX engine's, so that the engines aggregate apart), seed and
    profile, and its best model's protocol result."""

    run_dir: str
    algo: str
    seed: int
    profile: str
    passed: int
    tests: int
    mean_iae: float
    #: wall time and steps of the first evaluation passing every test (NaN if none did)
    time_to_spec_s: float
    steps_to_spec: float
    #: the final model.zip's protocol result
    final_passed: int = 0
    final_mean_iae: float = math.nan
    #: mean pass count of the last LAST_K periodic evaluations (NaN without evaluations)
    last_k_passed: float = math.nan
    #: wall time and steps of the first evaluation after which the last STABLE_K all pass (NaN if none)
    time_to_stable_s: float = math.nan
    steps_to_stable: float = math.nan
    #: the periodic evaluations: (steps, protocol tests passed)
    curve: tuple[tuple[int, int], ...] = ()
    #: where the run stopped at spec (steps, wall s; NaN where it trained to its budget)
    stopped_steps: float = math.nan
    stopped_s: float = math.nan


#: the evaluations at the end of a run whose pass counts measure its stability
LAST_K = 10
#: a spec is stable from the first evaluation after which this many in a row pass every test
STABLE_K = 5


def stable_from(evals: list[dict[str, Any]], k: int = STABLE_K) -> dict[str, Any] | None:
    """The first evaluation that ends ``k`` in a row passing every test, from which every later one passes too."""
    ok = [e["passed"] == e["tests"] for e in evals]
    for i in range(k - 1, len(evals)):
        if all(ok[i - k + 1 : i + 1]) and all(ok[i:]):
            return evals[i]
    return None


def iqm(x: Any, axis: int = -1) -> Any:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    from scipy import stats

    return stats.trim_mean(x, 0.25, axis=axis)


def collect(run_dirs: list[str]) -> list[RunResult]:
    """Score each run directory's best model (``best_model.zip``, or ``.npz`` from the JAX engine) with the
    protocol and read its evaluations."""
    from agents.policies.agent import load_agent, model_file
    from halfquad_gym.benchmark import run_protocol

    out = []
    for d in run_dirs:
        path = Path(d)
        best = model_file(path, "best_model")
        if not best.exists():
            raise FileNotFoundError(f"{d}: no best_model.zip or .npz (is it a run directory of halfquad train?)")
        agent = load_agent(best)
        cfg = agent.config
        s = run_protocol(agent, profile=cfg.profile, dt=agent.dt, record=False, name=str(path)).summary()
        final_model = model_file(path, "model")
        f = (
            run_protocol(load_agent(final_model), profile=cfg.profile, dt=agent.dt, record=False).summary()
            if final_model.exists()
            else {"passed": 0, "mean_iae": math.nan}
        )
        evals = json.loads((path / "evaluations.json").read_text()) if (path / "evaluations.json").exists() else []
        first = next((e for e in evals if e["passed"] == e["tests"]), None)
        stable = stable_from(evals)
        last = [e["passed"] for e in evals[-LAST_K:]]
        stop = stop_of(path)
        out.append(
            RunResult(
                str(path),
                run_label(cfg),
                cfg.seed,
                str(cfg.profile),
                s["passed"],
                s["tests"],
                s["mean_iae"],
                float(first["wall_s"]) if first else math.nan,
                float(first["timesteps"]) if first else math.nan,
                final_passed=int(f["passed"]),
                final_mean_iae=float(f["mean_iae"]),
                last_k_passed=float(np.mean(last)) if last else math.nan,
                time_to_stable_s=float(stable["wall_s"]) if stable else math.nan,
                steps_to_stable=float(stable["timesteps"]) if stable else math.nan,
                curve=tuple((int(e["timesteps"]), int(e["passed"])) for e in evals),
                stopped_steps=float(stop["timesteps"]) if stop else math.nan,
                stopped_s=float(stop["wall_s"]) if stop else math.nan,
            )
        )
    return out


def run_label(cfg: Any) -> str:
    """What a run is grouped under: its algorithm, with the engine where it is JAX and the learners where several
    trained (``sac``, ``sac (2 learners)``, ``ppo (jax)``)."""
    label = cfg.algo if cfg.engine == "sb3" else f"{cfg.algo} ({cfg.engine})"
    return f"{label} ({cfg.learners} learners)" if cfg.learners > 1 else label


def performance_profile(passed: list[int], tests: int) -> list[float]:
    """The fraction of runs passing at least k tests, for k = 0 .. ``tests``."""
    x = np.asarray(passed)
    return [float(np.mean(x >= k)) for k in range(tests + 1)]


def _interval(x: np.ndarray, seed: int = 0) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the IQM (NaN for fewer than two runs)."""
    from scipy import stats

    x = x[np.isfinite(x)]  # a run without a final model has none
    if x.size < 2 or np.all(x == x[0]):
        v = float(x[0]) if x.size and np.all(x == x[0]) else math.nan
        return v, v
    res = stats.bootstrap(
        (x,),
        iqm,
        confidence_level=0.95,
        n_resamples=5000,
        method="percentile",
        random_state=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def aggregate(results: list[RunResult]) -> list[dict[str, Any]]:
    """One row per algorithm (and profile): seeds, pass counts, IQM IAE with its interval, IQM time to spec."""
    rows = []
    groups: dict[tuple[str, str], list[RunResult]] = {}
    for r in results:
        groups.setdefault((r.algo, r.profile), []).append(r)
    for (algo, profile), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r.seed)
        iae = np.array([r.mean_iae for r in rs])
        lo, hi = _interval(iae)
        reached = np.array([r.time_to_spec_s for r in rs if math.isfinite(r.time_to_spec_s)])
        steps = np.array([r.steps_to_spec for r in rs if math.isfinite(r.steps_to_spec)])
        stable = np.array([r.time_to_stable_s for r in rs if math.isfinite(r.time_to_stable_s)])
        stable_steps = np.array([r.steps_to_stable for r in rs if math.isfinite(r.steps_to_stable)])
        final_iae = np.array([r.final_mean_iae for r in rs])
        last = np.array([r.last_k_passed for r in rs if math.isfinite(r.last_k_passed)])
        tests = rs[0].tests
        rows.append(
            {
                "algo": algo,
                "profile": profile,
                "seeds": [r.seed for r in rs],
                "passed": [r.passed for r in rs],
                "tests": tests,
                "all_pass": sum(r.passed == r.tests for r in rs),
                "iqm_iae": float(iqm(iae)),
                "iqm_iae_ci95": [lo, hi],
                "final_passed": [r.final_passed for r in rs],
                "final_all_pass": sum(r.final_passed == r.tests for r in rs),
                "iqm_final_iae": float(iqm(final_iae)),
                "iqm_final_iae_ci95": list(_interval(final_iae)),
                "last_k": LAST_K,
                "last_k_passed": [r.last_k_passed for r in rs],
                "iqm_last_k_passed": float(iqm(last)) if last.size else math.nan,
                "final_profile": performance_profile([r.final_passed for r in rs], tests),
                "reached_spec": int(reached.size),
                "iqm_time_to_spec_s": float(iqm(reached)) if reached.size else math.nan,
                "iqm_steps_to_spec": float(iqm(steps)) if steps.size else math.nan,
                "reached_stable": int(stable.size),
                "iqm_time_to_stable_s": float(iqm(stable)) if stable.size else math.nan,
                "iqm_steps_to_stable": float(iqm(stable_steps)) if stable_steps.size else math.nan,
                "stopped_steps": [r.stopped_steps for r in rs],
                "stopped_at_spec": sum(math.isfinite(r.stopped_steps) for r in rs),
            }
        )
    return rows


def _when(t: float, steps: float) -> str:
    return "-" if not math.isfinite(t) else f"{t:.0f} s, {steps:.0f}"


def _stops(row: dict[str, Any]) -> str:
    steps = ", ".join("-" if not math.isfinite(x) else f"{x / 1000:.3g}k" for x in row["stopped_steps"])
    return f"{steps} ({row['stopped_at_spec']}/{len(row['seeds'])})"


def to_markdown(rows: list[dict[str, Any]]) -> str:
    """The aggregate as two markdown tables: the best and final models, then stability and time to spec."""
    lines = [
        "| algorithm | profile | seeds | best model (validation): tests passed per seed | IQM IAE [95 % CI] "
        "| final model: tests passed per seed | IQM IAE [95 % CI] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        n = len(r["seeds"])
        (lo, hi), (flo, fhi) = r["iqm_iae_ci95"], r["iqm_final_iae_ci95"]
        best = ", ".join(f"{p}/{r['tests']}" for p in r["passed"]) + f" ({r['all_pass']}/{n} at all)"
        final = ", ".join(f"{p}/{r['tests']}" for p in r["final_passed"]) + f" ({r['final_all_pass']}/{n} at all)"
        lines.append(
            f"| {r['algo']} | {r['profile']} | {n} | {best} | {r['iqm_iae']:.3f} [{lo:.3f}, {hi:.3f}] "
            f"| {final} | {r['iqm_final_iae']:.3f} [{flo:.3f}, {fhi:.3f}] |"
        )
    lines += [
        "",
        f"| algorithm | mean pass count of the last {LAST_K} evaluations, per seed (IQM) "
        f"| reached all tests | IQM time to all tests (s, steps) | reached a stable spec ({STABLE_K} in a row, "
        "to the end) | IQM time to it | stopped at spec, per seed (-: its budget) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        n = len(r["seeds"])
        last = ", ".join("-" if not math.isfinite(x) else f"{x:.1f}" for x in r["last_k_passed"])
        iqm = r["iqm_last_k_passed"]  # NaN where no run evaluated (--eval-freq 0)
        last += f" ({iqm:.2f})" if math.isfinite(iqm) else " (no evaluations)"
        lines.append(
            f"| {r['algo']} | {last} | {r['reached_spec']}/{n} "
            f"| {_when(r['iqm_time_to_spec_s'], r['iqm_steps_to_spec'])} | {r['reached_stable']}/{n} "
            f"| {_when(r['iqm_time_to_stable_s'], r['iqm_steps_to_stable'])} | {_stops(r)} |"
        )
    return "\n".join(lines)


def plot(results: list[RunResult], path: str | Path) -> None:
    """The spread: each run's mean IAE and pass count, per algorithm, with the IQM marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = sorted({r.algo for r in results})
    # three panels stacked, so each stays legible at a page's column width
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(max(6.5, 1.1 * len(algos) + 2.5), 9.6))
    top = max(r.tests for r in results)
    for i, a in enumerate(algos):
        rs = [r for r in results if r.algo == a]
        x = i + np.linspace(-0.12, 0.12, len(rs)) if len(rs) > 1 else np.array([float(i)])
        iae = np.array([r.mean_iae for r in rs])
        ax1.plot(x, iae, "o", ms=5, label=a)
        ax1.hlines(iqm(iae), i - 0.25, i + 0.25, color="k", lw=1.5)
        ax2.plot(x - 0.04, [r.passed for r in rs], "s", ms=5, label="best (validation)" if i == 0 else None)
        ax2.plot(x + 0.04, [r.final_passed for r in rs], "x", ms=6, color="k", label="final" if i == 0 else None)
        ax3.step(range(top + 1), performance_profile([r.final_passed for r in rs], top), where="post", label=a)
    ax2.legend(fontsize=9)
    ax3.set_xlabel("tests passed, at least (final model)")
    ax3.set_ylabel("fraction of seeds")
    ax3.set_ylim(-0.03, 1.03)
    ax3.grid(True, alpha=0.3)
    ax3.legend(fontsize=9, ncol=2)
    ax3.set_title("performance profile over seeds", fontsize=11)
    for ax, label in ((ax1, "mean IAE of the best model (rad s)"), (ax2, f"tests passed (of {top})")):
        ax.set_xticks(range(len(algos)), algos)
        ax.set_xlim(-0.5, len(algos) - 0.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax2.set_ylim(-0.3, top + 0.3)
    ax2.yaxis.get_major_locator().set_params(integer=True)
    ax1.set_title("each seed (dots), IQM (bar)", fontsize=11)
    ax2.set_title("pass count per seed", fontsize=11)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def plot_curves(results: list[RunResult], path: str | Path) -> None:
    """Every seed's training curve (protocol tests passed per evaluation), with the median and the
    interquartile band across seeds, one panel per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    algos = sorted({r.algo for r in results})
    ncols = min(2, len(algos))  # wrapped, so each panel stays legible at a page's column width
    nrows = -(-len(algos) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.5 * ncols, 3.4 * nrows), squeeze=False, sharey=True)
    for ax in axes.flat[len(algos) :]:
        ax.set_visible(False)
    for ax, a in zip(axes.flat, algos, strict=False):
        rs = [r for r in results if r.algo == a and r.curve]
        for r in rs:
            steps, passed = np.array(r.curve).T
            ax.plot(steps, passed, lw=0.7, alpha=0.45, label=f"seed {r.seed}")
        if rs:
            # a run that stopped at spec holds its final model from there on: its last evaluation, carried on
            longest = max(rs, key=lambda r: len(r.curve)).curve
            curves = [
                list(r.curve)
                + ([(s, r.curve[-1][1]) for s, _ in longest[len(r.curve) :]] if math.isfinite(r.stopped_steps) else [])
                for r in rs
            ]
            n = min(len(c) for c in curves)  # the evaluations every seed has
            grid = np.array([[p for _, p in c[:n]] for c in curves], dtype=float)
            steps = np.array([s for s, _ in longest[:n]])
            q1, med, q3 = np.percentile(grid, [25, 50, 75], axis=0)
            ax.fill_between(steps, q1, q3, color="k", alpha=0.15, label="interquartile band")
            ax.plot(steps, med, color="k", lw=1.8, label="median")
            ax.legend(fontsize=8, ncol=2, loc="lower right")
        else:  # runs trained with --eval-freq 0 have no curve
            ax.text(0.5, 0.5, "no evaluations", transform=ax.transAxes, ha="center", va="center", color="0.4")
            ax.set_xticks([])
        ax.set_title(a)
        ax.set_xlabel("environment steps (thousands)")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}"))  # 6-digit labels collide
        ax.grid(True, alpha=0.3)
    top = max(r.tests for r in results)
    for row in axes:
        row[0].set_ylabel(f"protocol tests passed (of {top})")
    axes[0, 0].set_ylim(-0.3, top + 0.3)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def add_parser(sub: Any) -> None:
    """Add the ``report`` subcommand to the ``halfquad`` parser."""
    p = sub.add_parser("report", help="aggregate training runs across seeds: pass counts, IQM IAE with 95%% CI")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories of halfquad train")
    p.add_argument("--out", help="directory for report.md, report.json and report.png")
    p.set_defaults(func=run)


def write(results: list[RunResult], out: str | Path | None) -> str:
    """Print the aggregate of ``results`` and, with ``out``, write report.md, report.json and report.png there."""
    rows = aggregate(results)
    table = to_markdown(rows)
    print(table)
    if out:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "report.md", table + "\n")
        data = {"runs": [r.__dict__ for r in results], "aggregate": rows}
        atomic_write_text(out / "report.json", json.dumps(data, indent=2, default=float))
        plot(results, out / "report.png")
        plot_curves(results, out / "curves.png")
        print(f"wrote {out / 'report.md'}, {out / 'report.json'}, {out / 'report.png'}, {out / 'curves.png'}")
    return table


def run(args: argparse.Namespace) -> int:
    """``halfquad report``."""
    check_outputs(dirs={"--out": args.out})
    write(collect(args.runs), args.out)
    return 0
