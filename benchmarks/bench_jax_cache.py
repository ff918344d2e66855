"""The JAX engine's persistent compilation cache: the same run from a cold process, with the cache empty, warm
and off, side by side.

python benchmarks/bench_jax_cache.py [--seed 7] [--timesteps N] [--sb3]

Each run is ``halfquad train --engine jax --seed S`` in a process of its own, with a fresh
``HALFQUAD_HOME`` (so its own, empty cache at first); the second run finds the first one's
cache.  Prints each run's whole wall time and the compile time it printed, and the ratios;
``--sb3`` also runs SB3's PPO on the same seed (``halfquad train --algo ppo --learners 1``), the
reference of the JAX engine's target (a warm run in at most 0.2x its time).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(home: Path, out: Path, seed: int, timesteps: int | None, cache: bool, sb3: bool = False) -> tuple[float, float]:
    """One cold process: its wall time and the compile time it printed, s."""
    wall, compile_s, _ = run_logged(home, out, seed, timesteps, cache, sb3)
    return wall, compile_s


def run_logged(
    home: Path, out: Path, seed: int, timesteps: int | None, cache: bool, sb3: bool = False
) -> tuple[float, float, str]:
    """:func:`run`, with what the process printed (stdout, then stderr)."""
    env = {**os.environ, "HALFQUAD_HOME": str(home), "OMP_NUM_THREADS": "1"}
    if not cache:
        env["HALFQUAD_JAX_CACHE"] = "off"
    engine = ["--algo", "ppo", "--learners", "1"] if sb3 else ["--engine", "jax"]
    cmd = [sys.executable, "-m", "agents.cli", "train", *engine, "--seed", str(seed), "--out", str(out)]
    if timesteps is not None:
        cmd += ["--timesteps", str(timesteps)]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"error: {' '.join(cmd[2:])} failed:\n{res.stderr[-2000:]}")
    m = re.search(r"compiled in ([0-9.]+) s", res.stderr)
    return wall, float(m.group(1)) if m else float("nan"), res.stdout + res.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--timesteps", type=int, default=None, help="the recipe's budget by default")
    ap.add_argument("--sb3", action="store_true", help="also SB3's PPO on the same seed, the reference")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        home, out = Path(tmp) / "home", Path(tmp) / "runs"
        rows = [
            ("cache empty (first run)", run(home, out, args.seed, args.timesteps, cache=True)),
            ("cache warm (second run)", run(home, out, args.seed, args.timesteps, cache=True)),
            ("cache off", run(home, out, args.seed, args.timesteps, cache=False)),
        ]
        sb3 = run(home, out, args.seed, args.timesteps, cache=True, sb3=True)[0] if args.sb3 else None
    print(f"halfquad train --engine jax --seed {args.seed}, each a cold process")
    for label, (wall, compile_s) in rows:
        print(f"  {label:<24}: whole run {wall:6.1f} s, of which compiling the chunk {compile_s:5.1f} s")
    first, warm = rows[0][1], rows[1][1]
    print(f"  warm / empty           : whole run {warm[0] / first[0]:.2f}x, compile {warm[1] / first[1]:.2f}x")
    if sb3 is not None:
        print(f"  SB3 PPO, same seed     : whole run {sb3:6.1f} s; JAX warm / SB3 {warm[0] / sb3:.2f}x (target 0.2x)")


if __name__ == "__main__":
    main()
