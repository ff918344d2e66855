"""Single-environment speed: HalfQuadYaw-v0 against Pendulum-v1, side by side.

python benchmarks/bench_env.py [--seconds 2]
"""

import argparse

from agents import bench

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()
    print(f"machine: {bench.machine()}")
    bench.run_single(args)
