"""Vector-environment speed: HalfQuadYawVectorEnv against CartPoleVectorEnv, N = 1 .. 65536, and memory.

python benchmarks/bench_vector.py [--seconds 2]
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("vector", __doc__)
