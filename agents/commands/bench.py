"""Speed benchmarks, each measured side by side with its named reference in one run.

Run with ``halfquad bench`` or the scripts in ``benchmarks/``.  These are
measurements, not tests: they print numbers and ratios and never fail on speed.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import halfquad_gym  # noqa: F401  (registers HalfQuadYaw-v1)

__all__ = ["single_env", "machine", "BENCHMARKS"]


def print_rows(rows: list[tuple[str, str]]) -> None:
    """A benchmark's result lines: each label, aligned, then its figure."""
    width = max(len(label) for label, _ in rows)
    for label, figure in rows:
        print(f"  {label:<{width}} : {figure}")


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


class ApiOnly(gym.Env):
    """An environment that does nothing but ``HalfQuadYaw-v1``'s side of the API: it checks the action as
    the task does, and hands back a float32 observation of 5 entries, a reward, the time limit and an
    ``info`` with the task's 7 keys.  Its speed bounds any Python environment with that contract."""

    def __init__(self, **kwargs: Any) -> None:  # gym.make's entry point takes the spec's kwargs (none)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32)
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._k = 0
        return np.zeros(5, dtype=np.float32), self._info(0.0)

    def _info(self, x: float) -> dict[str, Any]:
        k = self._k
        return {"yaw": x, "yaw_rate": x, "voltage": x, "reference": x, "time": k * 0.02, "measured_yaw": x,
                "action_clipped": False}  # fmt: skip

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise ValueError(f"action must have shape (1,), got shape {a.shape}")
        x = float(a.item())
        if not math.isfinite(x):
            raise ValueError(f"action must be finite, got {x!r}")
        self._k += 1
        obs = np.array((x, x, x, x, x), dtype=np.float32)
        return obs, -abs(x), False, self._k >= 1000, self._info(x)


def single_env(seconds: float = 2.0, rounds: int = 3, profile: str = "lab") -> dict[str, float]:
    """Single-env steps/s of ``HalfQuadYaw-v1`` against ``Pendulum-v1``, and of :class:`ApiOnly`.

    Each is made with ``gym.make`` and its default wrappers and driven with the same
    seeded uniform random actions in [-1, 1]; rounds alternate and the best of each
    is kept.

    Returns
    -------
    dict
        ``halfquad``, ``pendulum`` and ``api_only`` steps/s; ``ratio`` (ours to Pendulum's) and
        ``api_only_ratio`` (ApiOnly's to Pendulum's: the most any environment with the task's API reaches).
    """
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(4096, 1)).astype(np.float32)
    ours = gym.make("HalfQuadYaw-v1", profile=profile)
    pend = gym.make("Pendulum-v1")
    api = gym.make(gym.envs.registration.EnvSpec("ApiOnly-v0", entry_point=ApiOnly))
    pend_acts = acts * 2.0  # Pendulum's box is [-2, 2]
    best = {"halfquad": 0.0, "pendulum": 0.0, "api_only": 0.0}
    for _ in range(rounds):
        for key, env, a in (("halfquad", ours, acts), ("pendulum", pend, pend_acts), ("api_only", api, acts)):
            best[key] = max(best[key], _steps_per_second(env, a, seconds))
    return {**best, "ratio": best["halfquad"] / best["pendulum"], "api_only_ratio": best["api_only"] / best["pendulum"]}


def print_single(res: dict[str, float], profile: str = "lab") -> None:
    print(f"single env ({profile} profile), gym.make with default wrappers, random actions")
    print_rows(
        [
            ("HalfQuadYaw-v1", f"{res['halfquad']:>12,.0f} steps/s"),
            ("Pendulum-v1", f"{res['pendulum']:>12,.0f} steps/s"),
            ("ratio", f"{res['ratio']:.2f}x Pendulum-v1 (floor: 1.5x)"),
            ("API alone", f"{res['api_only']:>12,.0f} steps/s: {res['api_only_ratio']:.2f}x Pendulum-v1, the ceiling"),
        ]
    )


def run_single(args: argparse.Namespace) -> None:
    print_single(single_env(seconds=args.seconds, profile="lab"), "lab")


def _rss_mb() -> float:
    """Resident memory of this process, MB (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _vec_steps_per_second(env: Any, actions: np.ndarray, seconds: float, hold: int = 1) -> float:
    env.reset(seed=0)
    n, k = 0, 0
    t0 = time.perf_counter()
    while True:
        for _ in range(10):
            env.step(actions[(k // hold) % len(actions)])
            k += 1
        n += 10
        now = time.perf_counter()
        if now - t0 >= seconds:
            return n * env.num_envs / (now - t0)


def vector_env(
    seconds: float = 2.0, sizes: Sequence[int] = (1, 64, 1024, 4096, 65536), profile: str = "lab", rounds: int = 3
) -> dict:
    """Steps/s of the native vector env against ``CartPoleVectorEnv``, and memory at each N.

    Two workloads on our side: a fresh uniform random action every step (the worst case
    for friction: the yaw reverses and sticks constantly, so most plants need the exact
    event solver every period) and random actions held for 0.5 s (25 steps), closer to
    what a trained policy does.  CartPole gets fresh random actions every step.  The
    three are measured in alternating rounds and the best of each is kept.
    """
    rng = np.random.default_rng(0)
    out: dict = {"rows": []}
    for n in sizes:
        acts = rng.uniform(-1, 1, size=(16, n, 1)).astype(np.float32)
        cp_acts = (acts[..., 0] > 0).astype(np.int64)
        base = _rss_mb()
        ours = gym.make_vec("HalfQuadYaw-v1", num_envs=n, vectorization_mode="vector_entry_point", profile=profile)
        _vec_steps_per_second(ours, acts, 0.2)  # warm: every array it allocates while stepping
        mem = _rss_mb() - base  # ours alone, before CartPole exists
        cp = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
        fresh = held = cart = 0.0
        for _ in range(rounds):
            fresh = max(fresh, _vec_steps_per_second(ours, acts, seconds))
            held = max(held, _vec_steps_per_second(ours, acts, seconds, hold=25))
            cart = max(cart, _vec_steps_per_second(cp, cp_acts, seconds))
        ours.close()
        cp.close()
        del ours, cp
        out["rows"].append({"n": n, "random": fresh, "held": held, "cartpole": cart, "memory_mb": mem})
    return out


def print_vector(res: dict, profile: str = "lab") -> None:
    print(f"vector env ({profile} profile) vs CartPoleVectorEnv, steps/s (sub-env steps per second)")
    print(f"  {'N':>6} | {'random a':>12} | {'held a':>12} | {'CartPole':>12} | ratio rnd | ratio held | mem MB")
    for r in res["rows"]:
        print(
            f"  {r['n']:>6} | {r['random']:>12,.0f} | {r['held']:>12,.0f} | {r['cartpole']:>12,.0f} | "
            f"{r['random'] / r['cartpole']:>8.2f}x | {r['held'] / r['cartpole']:>9.2f}x | {r['memory_mb']:6.1f}"
        )
    print("  goal: 1.0x CartPoleVectorEnv at N = 4096 (floor: 0.7x); < 100 MB above the baseline process at N = 65536")


def run_vector(args: argparse.Namespace) -> None:
    print_vector(vector_env(seconds=args.seconds))


def _protocol_times(names: tuple[str, ...], rounds: int, prefix: str = "") -> dict[str, float]:
    """The best of ``rounds`` wall times of the whole protocol, per baseline of ``names``, on ``lab`` and
    ``randomized``, keyed ``{prefix}{name}/{profile}``."""
    from baselines import make_baseline
    from halfquad_gym.benchmark import run_protocol

    res = {}
    for profile in ("lab", "randomized"):
        for name in names:
            best = math.inf
            for _ in range(rounds):
                t0 = time.perf_counter()
                run_protocol(make_baseline(name), profile=profile, name=name)
                best = min(best, time.perf_counter() - t0)
            res[f"{prefix}{name}/{profile}"] = best
    return res


def protocol(rounds: int = 3) -> dict[str, float]:
    """Wall time of the full benchmark protocol for the classical baselines."""
    return _protocol_times(("pd", "lqi", "kalman-lqi"), rounds)


def run_protocol_bench(args: argparse.Namespace) -> None:
    res = protocol()
    print("benchmark protocol wall time (7 tests x 20 s at 50 Hz; randomized: x 20 plants), best of 3")
    for k, v in res.items():
        print(f"  {k:24s} {v:6.2f} s")


def evaluation(rounds: int = 5) -> dict[str, dict[str, float]]:
    """Training's periodic evaluation, the protocol and the validation suite on ``lab``: one pass after the
    other against both in one pass (:func:`~halfquad_gym.benchmark.run_protocol_and_validation`), for LQI
    (numpy) and the shipped SAC agent (torch), in alternating rounds; the median of each, seconds."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as training's evaluations run
    try:
        return _evaluation_times(rounds)
    finally:
        torch.set_num_threads(threads)


def _evaluation_times(rounds: int) -> dict[str, dict[str, float]]:
    from agents.policies.loading import load_policy
    from halfquad_gym.benchmark import run_protocol, run_protocol_and_validation, run_validation

    res = {}
    for name in ("lqi", "pretrained"):
        policy = load_policy(name)[0]
        ways = {
            "apart": lambda p=policy: (run_protocol(p, record=False), run_validation(p)),
            "together": lambda p=policy: run_protocol_and_validation(p),
        }
        times: dict[str, list[float]] = {k: [] for k in ways}
        for way in ways.values():
            way()  # warm
        for _ in range(rounds):
            for k, way in ways.items():
                t0 = time.perf_counter()
                way()
                times[k].append(time.perf_counter() - t0)
        res[name] = {k: statistics.median(v) for k, v in times.items()}
    return res


def run_evaluation_bench(args: argparse.Namespace) -> None:
    print("training's evaluation on lab (protocol 7 tests + validation 52), median of 5 alternating rounds")
    for name, r in evaluation().items():
        ratio = r["together"] / r["apart"]
        print(f"  {name:10s} apart {r['apart']:.3f} s, in one pass {r['together']:.3f} s: {ratio:.2f}x")


def mpc(rounds: int = 3) -> dict[str, Any]:
    """MPC's solve time per control step and the protocol's wall time beside LQI's."""
    from agents.commands.compare import compute_time
    from baselines import make_baseline
    from baselines.mpc import MPCController, design_mpc
    from halfquad_gym.benchmark import run_protocol

    res: dict[str, Any] = {}
    steps = (10.0, 45.0, 90.0, 120.0, 180.0)
    for label, always in (("qp_when_bound_active", False), ("qp_every_step", True)):
        ctl = MPCController(design_mpc(0.02), always_solve=always)
        run_protocol(ctl, "lab", steps_deg=steps, name="mpc")
        t = np.array(ctl.stats["solve_times"]) * 1e3
        res[label] = {
            "solves": int(t.size),
            "steps": ctl.stats["steps"],
            "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)),
            "max_ms": float(t.max()),
            "max_iterations": ctl.stats["max_iterations"],
            "fallbacks": ctl.stats["fallbacks"],
        }
    res["predict"] = {name: compute_time(make_baseline(name), 0.02) for name in ("lqi", "mpc")}
    res.update(_protocol_times(("lqi", "mpc"), rounds, prefix="protocol/"))
    return res


def run_mpc_bench(args: argparse.Namespace) -> None:
    res = mpc()
    period = 20.0
    print("MPC (OSQP) per control step at 50 Hz, on the lab protocol plus the +/-120 and +/-180 deg steps")
    for label in ("qp_when_bound_active", "qp_every_step"):
        r = res[label]
        print(f"  {label:22s} {r['solves']:6d} QP solves in {r['steps']} steps, median {r['median_ms']:.3f} ms")
        print(
            f"  {'':22s} p99 {r['p99_ms']:.3f} ms, worst {r['max_ms']:.3f} ms = {r['max_ms'] / period:.3f} of "
            f"the {period:g} ms period"
        )
        print(f"  {'':22s} most iterations {r['max_iterations']}, fallbacks {r['fallbacks']}")
    for name, r in res["predict"].items():
        print(
            f"  predict, one observation, {name:4s}: median {r['median_ms']:.3f} ms, worst {r['max_ms']:.3f} ms "
            f"({r['max_ms'] / r['period_ms']:.3f} of the period)"
        )
    print("protocol wall time, best of 3 (lab: 7 tests; randomized: x 20 plants)")
    for profile in ("lab", "randomized"):
        a, b = res[f"protocol/lqi/{profile}"], res[f"protocol/mpc/{profile}"]
        print(f"  {profile:10s} lqi {a:6.2f} s   mpc {b:6.2f} s   mpc/lqi {b / a:5.2f}")


def sb3_adapter(timesteps: int = 16384, n_envs: int = 16) -> dict[str, float]:
    """PPO training throughput with the native adapter against ``DummyVecEnv`` of single envs."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from agents.training.vec_adapter import HalfQuadSB3VecEnv

    out = {}
    for name, make in (
        ("adapter", lambda: HalfQuadSB3VecEnv(n_envs, seed=0)),
        ("DummyVecEnv", lambda: make_vec_env("HalfQuadYaw-v1", n_envs=n_envs, seed=0)),
    ):
        env = make()
        model = PPO("MlpPolicy", env, n_steps=256, batch_size=1024, n_epochs=1, seed=0, device="cpu")
        t0 = time.perf_counter()
        model.learn(timesteps)
        out[name] = timesteps / (time.perf_counter() - t0)
        env.close()
    out["ratio"] = out["adapter"] / out["DummyVecEnv"]
    return out


def run_sb3(args: argparse.Namespace) -> None:
    res = sb3_adapter()
    print("PPO training throughput, n_envs = 16 (n_steps 256, one epoch per rollout)")
    print_rows(
        [
            ("native adapter", f"{res['adapter']:>10,.0f} steps/s"),
            ("DummyVecEnv", f"{res['DummyVecEnv']:>10,.0f} steps/s"),
            ("ratio", f"{res['ratio']:.2f}x DummyVecEnv"),
        ]
    )


def _fresh_process_seconds(code: list[str]) -> float:
    """Wall time of one fresh Python process running ``code`` (argv after the interpreter)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *code], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def startup(runs: int = 7) -> dict[str, float]:
    """Fresh-process start-up: ``gym.make("HalfQuadYaw-v1")`` against ``gym.make("Pendulum-v1")``, and
    ``halfquad --help``; median of ``runs`` alternating runs each.

    Returns
    -------
    dict
        ``halfquad``, ``pendulum``, ``help`` and ``interpreter`` (an empty process) in s,
        and ``ratio`` of the first two.
    """
    cases = {
        "halfquad": ["-c", "import gymnasium as gym, halfquad_gym; gym.make('HalfQuadYaw-v1').reset(seed=0)"],
        "pendulum": ["-c", "import gymnasium as gym; gym.make('Pendulum-v1').reset(seed=0)"],
        "help": ["-c", "import sys; from agents.cli import main; sys.argv = ['halfquad', '--help']; main()"],
        "interpreter": ["-c", "pass"],
    }
    for code in cases.values():  # warm the file cache
        subprocess.run([sys.executable, *code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(runs):
        for k, code in cases.items():
            times[k].append(_fresh_process_seconds(code))
    res = {k: statistics.median(v) for k, v in times.items()}
    res["ratio"] = res["halfquad"] / res["pendulum"]
    return res


def run_startup(args: argparse.Namespace) -> None:
    res = startup()
    print("fresh-process start-up, median of 7 alternating runs")
    seconds = {"halfquad": "gym.make('HalfQuadYaw-v1')", "pendulum": "gym.make('Pendulum-v1')"}
    rows = [(label, f"{res[key]:.3f} s") for key, label in seconds.items()]
    rows.append(("ratio", f"{res['ratio']:.2f}x Pendulum-v1 (target <= 1.5x)"))
    rows.append(("halfquad --help", f"{res['help']:.3f} s (target < 1 s)"))
    print_rows([*rows, ("empty interpreter", f"{res['interpreter']:.3f} s")])


#: name -> runner(args)
BENCHMARKS: dict[str, Callable] = {
    "import": run_startup,
    "single": run_single,
    "vector": run_vector,
    "protocol": run_protocol_bench,
    "evaluation": run_evaluation_bench,
    "mpc": run_mpc_bench,
    "sb3": run_sb3,
}


def script_main(name: str, doc: str | None = None) -> None:
    """Entry point of a ``benchmarks/`` script: ``--seconds``, the machine line, one benchmark."""
    import argparse

    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement round")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    BENCHMARKS[name](args)


def add_parser(sub: Any) -> None:
    """Add the ``bench`` subcommand to the ``halfquad`` parser."""
    b = sub.add_parser("bench", help="speed benchmarks against Gymnasium's own environments")
    b.add_argument(
        "which", nargs="?", default="all", choices=["all", *BENCHMARKS], help="which benchmark (default all)"
    )
    b.add_argument("--seconds", type=float, default=2.0, help="seconds per measurement round")
    b.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    names = list(BENCHMARKS) if args.which == "all" else [args.which]
    print(f"machine: {machine()}")
    for name in names:
        BENCHMARKS[name](args)
        print()
    return 0
