"""Single-environment speed: HalfQuadYaw-v1 against Pendulum-v1, side by side.

python benchmarks/bench_env.py [--seconds 2]
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("single", __doc__)
