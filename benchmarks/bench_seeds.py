"""Every seed at spec: each seed's final and validation-picked pass counts and its wall time, per engine.

The main job's promise is measured here, not on one lucky seed: ``python train.py`` (SB3,
two learners side by side, one kept: agents.training.learners) runs once per seed, ``--jobs``
of them side by side (one torch thread per learner), and the JAX
engine trains all the seeds in one call (``halfquad train --engine jax --seeds``).  Each
run is the default recipe, stop at spec included, as a user gets it; extra ``halfquad
train`` flags follow ``--``.  It prints one row per seed (picked and final models on the
protocol, where the run stopped, its wall time) and, per engine, how many seeds reached
7/7 with each model.  ``--engines sb3 sb3-one`` also trains each seed with one learner
(``--learners 1``, alone on the machine, as the main job ran before two learners) and
prints the ratio of the two wall times.

    python benchmarks/bench_seeds.py [--engines sb3 sb3-one jax] [--seeds 0-9] [--jobs 1] [--out DIR] [-- FLAGS]
    python benchmarks/bench_seeds.py --from DIR      # the table again, from the runs of an earlier call

The seeds that recipes are chosen on are 100 to 109 (docs/results/training-studies.md); 0 to 9 are the
ones reported.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from agents.training.grammar import parse_seeds

ROOT = Path(__file__).resolve().parents[1]


def _train(args: list[str], log: Path) -> float:
    """One ``python train.py`` process; returns its wall time (its output goes to ``log``)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.time()
    with open(log, "w") as f:
        subprocess.run(
            [sys.executable, str(ROOT / "train.py"), *args, "--no-progress"], stdout=f, stderr=f, env=env, check=True
        )
    return time.time() - t0


#: what each ``--engines`` name runs: the main job, and the main job of one learner (0.3.0's before two)
SB3_RUNS = {"sb3": [], "sb3-one": ["--learners", "1"]}
TITLES = {
    "sb3": "sb3 (python train.py)",
    "sb3-one": "sb3, one learner (python train.py --learners 1)",
    "jax": "jax (halfquad train --engine jax)",
}


def run_sb3(seeds: list[int], jobs: int, out: Path, extra: list[str], name: str = "sb3") -> dict[int, float]:
    """One run per seed, ``jobs`` side by side; returns each seed's wall time (kept in ``wall_s.txt`` too)."""

    def one(seed: int) -> tuple[int, float]:
        d = out / name / str(seed)
        d.mkdir(parents=True)
        t = _train(["--seed", str(seed), "--out", str(d), *SB3_RUNS[name], *extra], d / "train.log")
        (d / "wall_s.txt").write_text(f"{t:.1f}\n")
        print(f"{name} seed {seed}: {t:.0f} s", file=sys.stderr, flush=True)
        return seed, t

    with ThreadPoolExecutor(jobs) as pool:
        return dict(pool.map(one, seeds))


def run_jax(seeds: list[int], out: Path, extra: list[str]) -> float:
    """All seeds in one compiled program; returns the call's wall time."""
    d = out / "jax"
    d.mkdir(parents=True)
    text = ",".join(map(str, seeds))
    t = _train(["--engine", "jax", "--seeds", text, "--out", str(d), *extra], d / "train.log")
    print(f"jax seeds {text}: {t:.0f} s in one call", file=sys.stderr, flush=True)
    return t


def rows(engine_dir: Path) -> list[dict]:
    """Each run directory under ``engine_dir``: seed, picked and final pass counts, stop, training time."""
    from agents.training.evaluations import stop_of
    from agents.training.learners import LEARNERS_FILE, learners_of

    out = []
    for cfg_path in sorted(engine_dir.rglob("config.yaml")):
        d = cfg_path.parent
        if (d.parent / LEARNERS_FILE).exists():  # a learner of a run: the run's own row counts it
            continue
        if not (d / "scorecard_final.json").exists():
            print(f"{d}: not finished (no scorecard_final.json), left out", file=sys.stderr)
            continue
        cfg = yaml.safe_load(cfg_path.read_text())
        best = json.loads((d / "scorecard.json").read_text())["summary"]
        final = json.loads((d / "scorecard_final.json").read_text())["summary"]
        stop = stop_of(d)
        record = learners_of(d)
        kept = f"{record['kept']} of {len(record['learners'])}" if record else "-"
        out.append(
            {
                "seed": cfg["seed"],
                "kept": kept,
                "algo": cfg["algo"],
                "picked": best["passed"],
                "final": final["passed"],
                "tests": final["tests"],
                "picked_iae": best["mean_iae"],
                "final_iae": final["mean_iae"],
                "stopped": stop["timesteps"] if stop else None,
                "budget": cfg["timesteps"],
                "train_s": cfg["wall_s"],
            }
        )
    return sorted(out, key=lambda r: r["seed"])


def table(engine: str, rs: list[dict], walls: dict[int, float] | None, call_s: float | None) -> str:
    lines = [
        f"### {engine}",
        "",
        "| seed | learner kept | picked | final | mean IAE picked, final "
        "| stopped at (steps) | training (s) | whole process (s) |",
        "|---" * 8 + "|",
    ]
    for r in rs:
        whole = f"{walls[r['seed']]:.0f}" if walls and r["seed"] in walls else "-"
        stop = f"{r['stopped']}" if r["stopped"] is not None else f"budget ({r['budget']})"
        iae = f"{r['picked_iae']:.3f}, {r['final_iae']:.3f}"
        lines.append(
            f"| {r['seed']} | {r['kept']} | {r['picked']}/{r['tests']} | {r['final']}/{r['tests']} "
            f"| {iae} | {stop} | {r['train_s']:.0f} | {whole} |"
        )
    n = len(rs)
    picked = sum(r["picked"] == r["tests"] for r in rs)
    final = sum(r["final"] == r["tests"] for r in rs)
    both = sum(r["picked"] == r["tests"] == r["final"] for r in rs)
    lines += [
        "",
        f"{engine}: picked 7/7 on {picked} of {n} seeds, final 7/7 on {final} of {n}, both on {both} of {n}"
        + (f"; all seeds in one call: {call_s:.0f} s" if call_s else ""),
    ]
    if walls:
        w = sorted(walls.values())
        lines[-1] += f"; one process {w[0]:.0f} to {w[-1]:.0f} s (median {w[len(w) // 2]:.0f})"
    return "\n".join(lines)


def walls_of(engine_dir: Path) -> dict[int, float]:
    """Each seed's whole-process wall time, as :func:`run_sb3` kept it."""
    return {int(f.parent.name): float(f.read_text()) for f in engine_dir.glob("*/wall_s.txt")}


def ratio_line(two: dict[int, float], one: dict[int, float]) -> str:
    """The main job's wall time over one learner's, per seed trained both ways."""
    seeds = sorted(set(two) & set(one))
    if not seeds:
        return ""
    r = [two[s] / one[s] for s in seeds]
    per = ", ".join(f"{s}: {two[s]:.0f}/{one[s]:.0f} s" for s in seeds)
    total = sum(two[s] for s in seeds) / sum(one[s] for s in seeds)
    return f"two learners over one, whole process: median ratio {sorted(r)[len(r) // 2]:.2f}, total {total:.2f} ({per})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--engines",
        nargs="+",
        choices=("sb3", "sb3-one", "jax"),
        default=["sb3", "jax"],
        help="sb3: python train.py; sb3-one: the same with --learners 1, one after another; jax: "
        "halfquad train --engine jax (default: sb3 jax)",
    )
    ap.add_argument("--seeds", default="0-9", help="seeds (default 0-9)")
    ap.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="SB3 runs side by side (default 1: each run trains its two learners side by side, one "
        "per core on 2 cores; 2 with -- --learners 1)",
    )
    ap.add_argument("--out", help="where the runs go (default: a temporary folder, removed after)")
    ap.add_argument("--from", dest="source", help="print the table of an earlier call's --out, train nothing")
    ap.add_argument("extra", nargs="*", help="after --: flags for every halfquad train run")
    args = ap.parse_args()
    if args.source:
        src = Path(args.source)
        for engine in ("sb3", "sb3-one", "jax"):
            if (src / engine).exists():
                print(table(TITLES[engine], rows(src / engine), walls_of(src / engine) or None, None) + "\n")
        print(ratio_line(walls_of(src / "sb3"), walls_of(src / "sb3-one")))
        return
    seeds = parse_seeds(args.seeds)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        results = []
        walls: dict[str, dict[int, float]] = {}
        for name in ("sb3", "sb3-one"):
            if name in args.engines:
                walls[name] = run_sb3(seeds, args.jobs if name == "sb3" else 1, out, args.extra, name)
                results.append(table(TITLES[name], rows(out / name), walls[name], None))
        if "jax" in args.engines:
            call = run_jax(seeds, out, args.extra)
            results.append(table(TITLES["jax"], rows(out / "jax"), None, call))
        if len(walls) == 2:
            results.append(ratio_line(walls["sb3"], walls["sb3-one"]))
        print("\n\n".join(results))


if __name__ == "__main__":
    main()
