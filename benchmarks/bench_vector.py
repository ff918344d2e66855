"""Vector-environment speed: HalfQuadYawVectorEnv against CartPoleVectorEnv, N = 1 .. 65536, and memory.

python benchmarks/bench_vector.py [--seconds 2]
"""

import argparse

from agents import bench

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args()
    print(f"machine: {bench.machine()}")
    bench.run_vector(args)
