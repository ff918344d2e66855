"""Training benchmarks.

Time to spec (default): wall time and steps until the default ``python train.py`` first
passes every spec on ``lab_square`` in its periodic evaluation (target: 10 minutes or
less on 2 cores).

Threads (``--threads-compare``): steps/s of a short SAC run with 1 and with 2 torch
threads, on an idle machine and beside a second training (the "loaded" machine of two
trainings side by side on 2 cores), printing each ratio to the 1-thread figure.

    python benchmarks/bench_train.py [--algo sac] [--timesteps N]
    python benchmarks/bench_train.py --threads-compare [--steps 6000]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agents.commands import bench


def time_to_spec(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "train.py", "--algo", args.algo, "--out", out, "--no-progress"]
        if args.timesteps:
            cmd += ["--timesteps", str(args.timesteps)]
        t0 = time.time()
        subprocess.run(cmd, check=True)
        total = time.time() - t0
        (run,) = Path(out).iterdir()
        evals = json.loads((run / "evaluations.json").read_text())
    first = next((e for e in evals if e["lab_square_passed"]), None)
    first_all = next((e for e in evals if e["passed"] == e["tests"]), None)
    print(f"whole run (train + final scoring): {total:.0f} s")
    if first:
        print(
            f"first lab_square pass: {first['wall_s']:.0f} s of training, {first['timesteps']} steps (target <= 600 s)"
        )
    else:
        print("lab_square never passed every spec in the periodic evaluations")
    if first_all:
        print(f"first 7/7: {first_all['wall_s']:.0f} s, {first_all['timesteps']} steps")


def _train_cmd(out: str, steps: int, threads: int) -> list[str]:
    return [
        sys.executable,
        "train.py",
        "--timesteps",
        str(steps),
        "--eval-freq",
        "0",
        "--checkpoint-freq",
        "0",
        "--threads",
        str(threads),
        "--out",
        out,
        "--no-progress",
        "--set",
        "learning_starts=500",
    ]


def _timed(steps: int, threads: int, load: bool) -> float:
    """Steps/s of one short training (the final scoring excluded), optionally beside a second one."""
    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryDirectory() as other:
        env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
        rival = None
        if load:  # the same training, side by side, with the same thread count
            rival = subprocess.Popen(
                _train_cmd(other, 10 * steps, threads), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
            time.sleep(5.0)
        try:
            subprocess.run(_train_cmd(out, steps, threads), env=env, check=True, capture_output=True)
        finally:
            if rival is not None:
                rival.kill()
                rival.wait()
        (run,) = Path(out).iterdir()
        wall = float(__import__("yaml").safe_load((run / "config.yaml").read_text())["wall_s"])
    return steps / wall


def threads_compare(args: argparse.Namespace) -> None:
    print(f"SAC, {args.steps} steps, 4 plants; steps/s (ratio to 1 thread)")
    for load in (False, True):
        one = _timed(args.steps, 1, load)
        two = _timed(args.steps, 2, load)
        what = "beside a second training" if load else "idle machine"
        print(f"  {what:26s} 1 thread {one:7.0f}   2 threads {two:7.0f} ({two / one:.2f}x)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", default="sac")
    ap.add_argument("--timesteps", type=int, default=None)
    ap.add_argument("--threads-compare", action="store_true")
    ap.add_argument("--steps", type=int, default=6000)
    args = ap.parse_args()
    print(f"machine: {bench.machine()}")
    threads_compare(args) if args.threads_compare else time_to_spec(args)
