"""PPO training throughput at n_envs = 16: the native SB3 adapter against DummyVecEnv.

python benchmarks/bench_sb3.py
"""

from agents.commands import bench

if __name__ == "__main__":
    bench.script_main("sb3", __doc__)
