"""The environment's speed before and after a change, side by side in one run, with where the time goes.

python benchmarks/bench_before_after.py REV [--which single|vector] [--rounds 3] [--seconds 1] [--profile-steps N]

``REV`` is a git revision of this repository (a commit, a tag, ``HEAD~1``).  Its tree is
exported with ``git archive`` into a temporary folder (the checkout is not touched), and
each round runs one fresh process on it and one on the working tree, in turn (the first
of the two alternates from round to round), so that both see the same machine.  Each
process measures the environment and its Gymnasium reference (``Pendulum-v1`` for the
single env, ``CartPoleVectorEnv`` at N = 4096 for the vector env) and then profiles a
fixed number of steps with :mod:`cProfile`.  Prints the
best of the rounds for each (the environment's and its reference's, each its own best), the
ratios to the reference and to the revision, and the profile as
each module's share of a step (in microseconds of profiled time, which cProfile inflates
about evenly).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
N_VECTOR = 4096


def _steps_per_second(step, reset, seconds: float, batch: int) -> float:
    reset()
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(100):
            step()
        n += 100
        now = time.perf_counter()
        if now - t0 >= seconds:
            return n * batch / (now - t0)


def _module(filename: str) -> str:
    """The profile's group of a function: the project's module, or the library it belongs to."""
    parts = Path(filename).parts
    for pkg in ("halfquad_gym", "agents", "baselines"):
        if pkg in parts:
            i = len(parts) - 1 - parts[::-1].index(pkg)
            return ".".join(parts[i:]).removesuffix(".py")
    for lib in ("numpy", "gymnasium"):
        if lib in parts:
            return lib
    return "builtins and numpy's C calls" if filename == "~" else "other"


def worker(which: str, seconds: float, profile_steps: int) -> dict:
    """Measure in this process (its ``halfquad_gym`` is the tree on ``sys.path``)."""
    import gymnasium as gym
    import numpy as np

    import halfquad_gym  # noqa: F401

    rng = np.random.default_rng(0)
    if which == "single":
        acts = rng.uniform(-1, 1, size=(4096, 1)).astype(np.float32)
        envs = {"ours": gym.make("HalfQuadYaw-v1", profile="lab"), "reference": gym.make("Pendulum-v1")}
        scale = {"ours": 1.0, "reference": 2.0}
        batch = 1
    else:
        acts = rng.uniform(-1, 1, size=(16, N_VECTOR, 1)).astype(np.float32)
        envs = {
            "ours": gym.make_vec("HalfQuadYaw-v1", num_envs=N_VECTOR, vectorization_mode="vector_entry_point"),
            "reference": gym.make_vec("CartPole-v1", num_envs=N_VECTOR, vectorization_mode="vector_entry_point"),
        }
        batch = N_VECTOR
    out: dict = {"package": str(Path(halfquad_gym.__file__).parent.parent)}
    for name, env in envs.items():
        k = [0]
        if which == "single":
            a = acts * scale[name]

            def step(env=env, a=a, k=k) -> None:
                _, _, term, trunc, _ = env.step(a[k[0] & 4095])
                k[0] += 1
                if term or trunc:
                    env.reset()
        else:
            a = acts if name == "ours" else (acts[..., 0] > 0).astype(np.int64)

            def step(env=env, a=a, k=k) -> None:
                env.step(a[k[0] & 15])
                k[0] += 1

        def reset(env=env) -> None:
            env.reset(seed=0)

        _steps_per_second(step, reset, 0.2, batch)  # warm
        out[name] = _steps_per_second(step, reset, seconds, batch)
        if name == "ours" and profile_steps:
            reset()
            prof = cProfile.Profile()
            prof.enable()
            for _ in range(profile_steps):
                step()
            prof.disable()
            shares: dict[str, float] = {}
            for (filename, _, _), (_, _, tottime, _, _) in pstats.Stats(prof).stats.items():  # type: ignore[attr-defined]
                group = _module(filename)
                shares[group] = shares.get(group, 0.0) + tottime
            out["profile_us"] = {g: s / profile_steps * 1e6 for g, s in shares.items()}
    return out


def _export(rev: str, into: Path) -> Path:
    """The tree of ``rev``, extracted under ``into`` (``git archive``; the checkout is left as it is)."""
    found = subprocess.run(
        ["git", "rev-parse", "--verify", "--quiet", "--end-of-options", f"{rev}^{{commit}}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if found.returncode != 0:
        sys.exit(f"error: {rev!r} names no commit of this repository; give a commit, a tag or a branch")
    commit = found.stdout.strip()
    data = subprocess.run(["git", "archive", "--format=tar", commit], cwd=ROOT, capture_output=True, check=True)
    tar = into / "tree.tar"
    tar.write_bytes(data.stdout)
    tree = into / "tree"
    with tarfile.open(tar) as t:
        t.extractall(tree, filter="data")
    return tree


def _run(tree: Path, which: str, seconds: float, profile_steps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        __file__,
        "--worker",
        which,
        "--seconds",
        str(seconds),
        "--profile-steps",
        str(profile_steps),
    ]
    res = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"error: the measurement on {tree} failed:\n{res.stderr[-2000:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if Path(out["package"]).resolve() != tree.resolve():
        sys.exit(f"error: the measurement imported halfquad_gym from {out['package']}, not from {tree}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", nargs="?", help="the revision to compare the working tree with")
    ap.add_argument("--which", choices=["single", "vector"], default="single")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=1.0, help="seconds per measurement")
    ap.add_argument("--profile-steps", type=int, default=None, help="steps profiled (default 20000 single, 500 vector)")
    ap.add_argument("--worker", choices=["single", "vector"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    steps = args.profile_steps
    if args.worker:
        print(json.dumps(worker(args.worker, args.seconds, steps or 0)))
        return
    if not args.rev:
        ap.error("give the revision to compare with, e.g. HEAD~1")
    if args.rounds < 1 or args.seconds <= 0 or (steps is not None and steps < 1):
        ap.error("--rounds and --profile-steps must be at least 1, --seconds above 0")
    steps = steps if steps is not None else (20000 if args.which == "single" else 500)
    ref_name = "Pendulum-v1" if args.which == "single" else f"CartPoleVectorEnv (N = {N_VECTOR})"
    with tempfile.TemporaryDirectory() as tmp:
        trees = {args.rev: _export(args.rev, Path(tmp)), "working tree": ROOT}
        best: dict[str, dict] = {}
        for r in range(args.rounds):
            for label, tree in list(trees.items())[:: 1 if r % 2 == 0 else -1]:
                res = _run(tree, args.which, args.seconds, steps if r == 0 else 0)  # the profile in round 1
                print(
                    f"round {r + 1}, {label}: {res['ours']:,.0f} steps/s, {ref_name} {res['reference']:,.0f}",
                    file=sys.stderr,
                )
                b = best.setdefault(label, dict(res))
                b["ours"], b["reference"] = max(b["ours"], res["ours"]), max(b["reference"], res["reference"])
    print(f"{args.which} env, best of {args.rounds} alternating rounds (sub-env steps per second)")
    for label, b in best.items():
        ratio = b["ours"] / b["reference"]
        print(f"  {label:<14}: {b['ours']:>14,.0f}   {ref_name} {b['reference']:>14,.0f}   {ratio:.2f}x")
    before, after = best[args.rev]["ours"], best["working tree"]["ours"]
    print(f"  working tree / {args.rev}: {after / before:.2f}x")
    print(f"where a step's time goes (cProfile, {steps} steps; us per step)")
    old, new = best[args.rev]["profile_us"], best["working tree"]["profile_us"]
    rows = [(g, old.get(g, 0.0), new.get(g, 0.0)) for g in sorted(set(old) | set(new))]
    rows.sort(key=lambda r: -max(r[1], r[2]))
    print(f"  {'module':<34} {args.rev[:12]:>12} {'working tree':>13}")
    for g, b_us, a_us in rows:
        if max(b_us, a_us) >= (0.5 if args.which == "vector" else 0.05):
            print(f"  {g:<34} {b_us:>12.2f} {a_us:>13.2f}")
    print(f"  {'total':<34} {sum(old.values()):>12.2f} {sum(new.values()):>13.2f}")


if __name__ == "__main__":
    main()
