"""Wall time of the full benchmark protocol for the classical baselines.

python benchmarks/bench_protocol.py
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("protocol", __doc__)
