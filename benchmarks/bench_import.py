"""Start-up time: a fresh process's gym.make("HalfQuadYaw-v1") against gym.make("Pendulum-v1"),
and ``halfquad --help``, side by side in one run (target: at most 1.5x Pendulum; help under 1 s).

python benchmarks/bench_import.py
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("import", __doc__)
