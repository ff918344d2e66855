"""SB3 against the JAX engine, side by side in one run on this machine.

1. ``--part cold``: for each algorithm, a cold process of ``halfquad train --engine sb3`` and one of
   ``--engine jax`` (seed 0, the default recipes, evaluations on): the wall time from launching the
   process to the first evaluation of a *stable* 7/7 on ``lab`` (the first evaluation that ends five
   in a row passing every test, after which every later one passes too: ``agents.commands.report.stable_from``),
   and to the end of the whole run (final scoring included).
2. ``--part seeds``: five seeds.  JAX: one process, ``--seeds 0-4`` in one compiled program.  SB3: five
   runs of the same algorithm, two side by side (``OMP_NUM_THREADS=1``, as two trainings on 2 cores
   should run).  Wall time of all five, and each seed's final and validation-picked model on the
   protocol.
3. ``--part env``: the JAX environment's steps/s (a batch under ``jit``, with its resets) against the
   numpy vector environment at N = 1024 and 4096, both on the same actions: fresh random ones every
   step, and random ones held for 25 steps.

Every figure comes from this run; each ratio is SB3 (or numpy) time over JAX time.

    python benchmarks/bench_jax_train.py [--part cold seeds env] [--algos ppo sac td3] [--engines sb3 jax]
                                         [--seeds-algo ppo]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agents.commands import bench
from agents.commands.report import stable_from


def _train(engine: str, algo: str, out: str, seeds: str | None = None, seed: int = 0) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "agents.cli", "train", "--engine", engine, "--algo", algo, "--out", out]
    cmd += ["--seeds", seeds] if seeds else ["--seed", str(seed)]
    if engine == "sb3":
        cmd += ["--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _runs(out: str) -> list[dict]:
    """Each run directory's evaluations and final scorecards."""
    res = []
    for d in sorted(Path(out).iterdir()):
        evals = json.loads((d / "evaluations.json").read_text())
        best = json.loads((d / "scorecard.json").read_text())["summary"]
        final = json.loads((d / "scorecard_final.json").read_text())["summary"]
        res.append({"dir": d.name, "evals": evals, "best": best["passed"], "final": final["passed"]})
    return res


def cold(algos: list[str], engines: tuple[str, ...] = ("sb3", "jax")) -> list[dict]:
    rows = []
    for algo in algos:
        row: dict = {"algo": algo}
        for engine in engines:
            with tempfile.TemporaryDirectory() as out:
                t0 = time.time()
                rc = _train(engine, algo, out).wait()
                total = time.time() - t0
                (run,) = _runs(out) if rc == 0 else [{"evals": [], "best": 0, "final": 0}]
            stable = stable_from(run["evals"])
            row[engine] = {
                "rc": rc,
                "total_s": total,
                "stable_s": (stable["clock"] - t0) if stable else None,
                "stable_steps": stable["timesteps"] if stable else None,
                "best": run["best"],
                "final": run["final"],
                "passed": [e["passed"] for e in run["evals"]],
            }
        rows.append(row)
        _print_cold([row])
    return rows


def _fmt(x: float | None) -> str:
    return "never" if x is None else f"{x:.0f} s"


def _print_cold(rows: list[dict]) -> None:
    def cells(x: dict | None) -> str:
        if x is None:  # not run (--engines)
            return "- | - | -"
        stable = _fmt(x["stable_s"]) + ("" if x["stable_s"] is None else f" ({x['stable_steps']} steps)")
        return f"{stable} | {x['total_s']:.0f} s | {x['best']}/7, {x['final']}/7"

    for r in rows:
        s, j = r.get("sb3"), r.get("jax")
        ratio = f"{s['stable_s'] / j['stable_s']:.1f}x" if s and j and s["stable_s"] and j["stable_s"] else "-"
        print(f"| {r['algo']} | {cells(s)} | {cells(j)} | {ratio} |", flush=True)
        for engine in ("sb3", "jax"):
            if r.get(engine):
                print(f"  {engine} tests passed per evaluation: {r[engine]['passed']}", flush=True)


def seeds(algo: str) -> dict:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.time()
        rc = _train("jax", algo, out, seeds="0-4").wait()
        jax_s = time.time() - t0
        jax_runs = _runs(out) if rc == 0 else []
    with tempfile.TemporaryDirectory() as out:
        t0 = time.time()
        pending = list(range(5))
        running: list[subprocess.Popen] = []
        while pending or running:
            while pending and len(running) < 2:
                running.append(_train("sb3", algo, out, seed=pending.pop(0)))
            running[0].wait()
            running = [p for p in running if p.poll() is None]
        sb3_s = time.time() - t0
        sb3_runs = _runs(out)
    res = {"algo": algo, "jax_s": jax_s, "sb3_s": sb3_s, "jax": jax_runs, "sb3": sb3_runs}
    for name, runs in (("SB3, five runs, two side by side", sb3_runs), ("JAX, --seeds 0-4 in one call", jax_runs)):
        wall = res["sb3_s"] if name.startswith("SB3") else res["jax_s"]
        print(
            f"{algo}, {name}: {wall:.0f} s; best (validation-picked) / final per seed: "
            f"{[(r['best'], r['final']) for r in runs]}; stable 7/7 in "
            f"{sum(stable_from(r['evals']) is not None for r in runs)}/5",
            flush=True,
        )
    print(f"ratio: {sb3_s / jax_s:.1f}x", flush=True)
    return res


def env_speed() -> list[dict]:
    import gymnasium as gym
    import numpy as np

    from halfquad_gym.jax_env import EpisodeBank, JaxYaw, jax, jnp

    rows = []
    k_steps = 400
    for n in (1024, 4096):
        y = JaxYaw(EpisodeBank.draw(range(n), profile="lab"))
        acts = np.random.default_rng(0).uniform(-1, 1, (16, n, 1)).astype(np.float32)
        row: dict = {"n": n}

        def run(state: object, seq: object, y: JaxYaw = y) -> object:
            def period(s: object, x: object) -> tuple:
                s, r, _ = y.step_and_reset(y.params, s, x[:, 0])
                return s, y.observation(s)[:, 0].sum() + r.sum()

            return jax.lax.scan(period, state, seq)

        for hold in (1, 25):
            seq = acts[(np.arange(k_steps) // hold) % 16]
            f = jax.jit(run)
            s0 = y.initial(y.params, jnp.arange(n))
            jseq = jnp.asarray(seq)
            jax.block_until_ready(f(s0, jseq))
            venv = gym.make_vec("HalfQuadYaw-v1", num_envs=n, vectorization_mode="vector_entry_point", profile="lab")
            venv.reset(seed=0)
            best_j = best_n = float("inf")
            for _ in range(3):  # alternating rounds, the best of each kept
                t = time.perf_counter()
                jax.block_until_ready(f(s0, jseq))
                best_j = min(best_j, time.perf_counter() - t)
                t = time.perf_counter()
                for act in seq:
                    venv.step(act)
                best_n = min(best_n, time.perf_counter() - t)
            venv.close()
            row[f"jax_{hold}"] = n * k_steps / best_j
            row[f"numpy_{hold}"] = n * k_steps / best_n
        rows.append(row)
        print(
            f"| {n} | {row['numpy_1']:,.0f} | {row['jax_1']:,.0f} | {row['jax_1'] / row['numpy_1']:.2f}x | "
            f"{row['numpy_25']:,.0f} | {row['jax_25']:,.0f} | {row['jax_25'] / row['numpy_25']:.2f}x |",
            flush=True,
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", nargs="+", default=["cold", "seeds", "env"], choices=["cold", "seeds", "env"])
    ap.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3"], choices=["ppo", "sac", "td3"])
    ap.add_argument("--seeds-algo", default="ppo", choices=["ppo", "sac", "td3"])
    ap.add_argument(
        "--engines",
        nargs="+",
        default=["sb3", "jax"],
        choices=["sb3", "jax"],
        help="--part cold: which engines to time (default both, side by side)",
    )
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    print(f"machine: {bench.machine()}")
    out: dict = {}
    if "cold" in args.part:
        print("\ncold process to a stable 7/7 on lab, seed 0, default recipes (evaluations included)")
        print(
            "| algo | SB3: to stable | SB3: whole run | SB3 best, final | JAX: to stable | JAX: whole run | "
            "JAX best, final | ratio (to stable) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        out["cold"] = cold(args.algos, tuple(args.engines))
    if "seeds" in args.part:
        print(f"\nfive seeds (0 to 4), {args.seeds_algo}")
        out["seeds"] = seeds(args.seeds_algo)
    if "env" in args.part:
        print("\nJAX env (jit, batch with resets) against the numpy vector env, lab profile, steps/s")
        print("| N | numpy, fresh a | JAX, fresh a | ratio | numpy, held a | JAX, held a | ratio |")
        print("|---|---|---|---|---|---|---|")
        out["env"] = env_speed()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
