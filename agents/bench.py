"""Speed benchmarks, each measured side by side with its named reference in one run.

Run with ``halfquad bench`` or the scripts in ``benchmarks/``.  These are
measurements, not tests: they print numbers and ratios and never fail on speed.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import halfquad_gym  # noqa: F401  (registers HalfQuadYaw-v0)

__all__ = ["single_env", "machine", "BENCHMARKS"]


def machine() -> str:
    """One line describing where the numbers were measured."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _steps_per_second(env: gym.Env, actions: np.ndarray, seconds: float) -> float:
    env.reset(seed=0)
    n, k = 0, 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(1000):
            _, _, term, trunc, _ = env.step(actions[k])
            k = (k + 1) % len(actions)
            if term or trunc:
                env.reset()
        n += 1000
        now = time.perf_counter()
        if now >= deadline:
            return n / (now - t0)


def single_env(seconds: float = 2.0, rounds: int = 3, profile: str = "lab") -> dict[str, float]:
    """Single-env steps/s of ``HalfQuadYaw-v0`` against ``Pendulum-v1``.

    Both are made with ``gym.make`` and its default wrappers and driven with the same
    seeded uniform random actions in [-1, 1]; rounds alternate and the best of each
    is kept.

    Returns
    -------
    dict
        ``halfquad`` and ``pendulum`` steps/s and their ``ratio``.
    """
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(4096, 1)).astype(np.float32)
    ours = gym.make("HalfQuadYaw-v0", profile=profile)
    pend = gym.make("Pendulum-v1")
    pend_acts = acts * 2.0  # Pendulum's box is [-2, 2]
    best_ours, best_pend = 0.0, 0.0
    for _ in range(rounds):
        best_ours = max(best_ours, _steps_per_second(ours, acts, seconds))
        best_pend = max(best_pend, _steps_per_second(pend, pend_acts, seconds))
    return {"halfquad": best_ours, "pendulum": best_pend, "ratio": best_ours / best_pend}


def print_single(res: dict[str, float], profile: str = "lab") -> None:
    print(f"single env ({profile} profile), gym.make with default wrappers, random actions")
    print(f"  HalfQuadYaw-v0 : {res['halfquad']:>12,.0f} steps/s")
    print(f"  Pendulum-v1    : {res['pendulum']:>12,.0f} steps/s")
    print(f"  ratio          : {res['ratio']:.2f}x Pendulum-v1 (target >= 1.0x)")


def run_single(args) -> None:
    print_single(single_env(seconds=args.seconds, profile="lab"), "lab")


#: name -> runner(args); extended by the vector and protocol benchmarks.
BENCHMARKS: dict[str, Callable] = {"single": run_single}
