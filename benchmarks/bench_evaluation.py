"""Training's periodic evaluation: the protocol and the validation suite apart, against both in one pass.

python benchmarks/bench_evaluation.py
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("evaluation", __doc__)
