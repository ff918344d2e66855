"""MPC's QP solve time per control step (median and worst, against the 20 ms period) and the
protocol's wall time with MPC beside LQI.

python benchmarks/bench_mpc.py
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("mpc", __doc__)
