"""Time to spec: wall time and steps until the default ``python train.py`` first passes every
spec on ``lab_square`` in its periodic evaluation (target: 10 minutes or less on 2 cores).

    python benchmarks/bench_train.py [--algo sac] [--timesteps N]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agents import bench

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--algo", default="sac")
    ap.add_argument("--timesteps", type=int, default=None)
    args = ap.parse_args()
    print(f"machine: {bench.machine()}")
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
        print(
            f"first evaluation passing all {first_all['tests']} tests: "
            f"{first_all['wall_s']:.0f} s, {first_all['timesteps']} steps"
        )
