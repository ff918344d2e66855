"""The JAX engine's replay sampling against rejax's own, side by side in one run on this machine.

SAC and TD3 with the engine's recipes (``agents/hyperparams/jax.yml``: 16 envs, 2 gradient
steps per iteration, minibatches of 256) on the ``lab`` training bank, one seed.  For each
replay buffer size, the environment steps per second of one compiled chunk of ``--steps``
steps, timed after its compile (the best of ``--repeat`` chunks), with

- rejax 0.1.3's ``ReplayBuffer.sample``: without replacement, over the whole buffer
  (``jax.random.choice`` with weights);
- SB3's sampling, which the engine uses (``agents.training.jax_engine.uniform_replay``): indices
  uniform over the stored entries, with replacement.

Each row prints both and their ratio (SB3's sampling over rejax's).

    python benchmarks/bench_replay.py [--algos sac td3] [--buffers 20000 100000] [--steps 4000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _steps_per_s(algo_name: str, buffer_size: int, steps: int, repeat: int, uniform: bool) -> float:
    from agents.training.config import TrainConfig
    from agents.training.jax_engine import build_learner, uniform_replay
    from agents.training.jax_recipe import load_jax_hyperparams
    from halfquad_gym.backend_jax import jax

    hp = load_jax_hyperparams(algo_name, [f"buffer_size={buffer_size}", f"eval_freq={steps}"])
    cfg = TrainConfig(
        algo=algo_name,
        engine="jax",
        timesteps=steps,
        eval_freq=steps,
        checkpoint_freq=0,
        average_steps=0,
        hyperparams=hp,
    )
    algo = build_learner(cfg, hp)
    init = (lambda rng: uniform_replay(algo.init_state(rng))) if uniform else algo.init_state
    ts = jax.jit(init)(jax.random.PRNGKey(0))
    chunk = jax.jit(lambda ts: algo.train(train_state=ts)[0]).lower(ts).compile()
    ts = jax.block_until_ready(chunk(ts))  # the buffer now holds a chunk's transitions
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        ts = jax.block_until_ready(chunk(ts))
        best = min(best, time.perf_counter() - t0)
    return steps / best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["sac", "td3"], choices=["sac", "td3"])
    p.add_argument("--buffers", nargs="+", type=int, default=[20_000, 100_000])
    p.add_argument("--steps", type=int, default=4000, help="environment steps per timed chunk")
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()
    print("| algo | buffer | rejax's sampling (steps/s) | SB3's sampling (steps/s) | ratio |")
    print("|---|---|---|---|---|")
    for algo in args.algos:
        for size in args.buffers:
            old = _steps_per_s(algo, size, args.steps, args.repeat, uniform=False)
            new = _steps_per_s(algo, size, args.steps, args.repeat, uniform=True)
            print(f"| {algo} | {size} | {old:.0f} | {new:.0f} | {new / old:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
