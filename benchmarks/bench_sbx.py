"""SBX (Stable-Baselines3's algorithms in JAX) against SB3, side by side in one run on this machine.

Both train the same recipe (``agents/hyperparams/<algo>.yml``) on the same batched environment
(``agents.training.sb3.make_env``: the numpy vector env behind SB3's ``VecEnv``, training's reward), for
the same steps after the same warm-up, one torch thread and one process each, one after the other.
The figure is environment steps per second of ``learn`` (SBX's compile included, as a user meets
it), and the ratio SB3 time over SBX time.  It measures the learner's speed only: SBX keeps SB3's
Python loop around every step and the numpy environment, so the evaluations and the stepping stay
where they are (``docs/results/training-studies.md``, The JAX engine: choosing the library).

Needs ``sbx-rl`` (not a dependency of this project).

    python benchmarks/bench_sbx.py [--algos sac td3 ppo] [--steps 20000]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _learn(lib: str, algo: str, steps: int) -> float:
    """Environment steps/s of ``steps`` steps of ``learn`` with ``lib`` ("sb3" or "sbx"), built as training
    builds its model (:func:`agents.training.sb3.make_model`)."""
    import tempfile

    import torch

    from agents.training.config import TrainConfig, load_hyperparams
    from agents.training.sb3 import make_env, make_model

    torch.set_num_threads(1)
    hp = load_hyperparams(algo)
    if algo != "ppo":  # the same warm-up for both, within the steps measured
        hp["learning_starts"] = min(int(hp.get("learning_starts", 0)), steps // 4)
    cfg = TrainConfig(algo=algo, n_envs=int(hp.get("n_envs", 4)), hyperparams=hp)
    cls = None
    if lib == "sbx":
        import sbx

        cls = {"sac": sbx.SAC, "td3": sbx.TD3, "ppo": sbx.PPO}[algo]
    with tempfile.TemporaryDirectory() as run_dir:
        model = make_model(cfg, make_env(cfg), Path(run_dir), cls)
        t = time.perf_counter()
        model.learn(total_timesteps=steps)
        return steps / (time.perf_counter() - t)


def main() -> None:
    from agents.commands import bench

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", nargs="+", default=["sac", "td3", "ppo"], choices=["sac", "td3", "ppo"])
    ap.add_argument("--steps", type=int, default=20000, help="environment steps per measurement (default 20000)")
    args = ap.parse_args()
    try:
        import sbx  # noqa: F401
    except ImportError:
        raise SystemExit("bench_sbx needs sbx-rl: pip install sbx-rl") from None
    print(f"machine: {bench.machine()}")
    print(f"learn() over {args.steps} environment steps, the project's recipes, lab, one thread each")
    print("| algo | SB3 steps/s | SBX steps/s | ratio |")
    print("|---|---|---|---|")
    for algo in args.algos:
        sb3_rate, sbx_rate = _learn("sb3", algo, args.steps), _learn("sbx", algo, args.steps)
        print(f"| {algo} | {sb3_rate:,.0f} | {sbx_rate:,.0f} | {sbx_rate / sb3_rate:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
