"""The JAX engine's warm run on every seed of a range, against SB3's PPO, in one script.

python benchmarks/bench_jax_seeds.py [--seeds 0-9] [--sb3-seeds 0,7]

First one run fills a fresh compilation cache (``HALFQUAD_HOME`` of its own); then each
seed's ``halfquad train --engine jax --seed S`` runs in a cold process with the cache warm,
as a user's every run after the first on a machine.  SB3's PPO (``halfquad train
--algo ppo --learners 1``) runs on the seeds of ``--sb3-seeds`` among them, one before the
first seed and the others after equal shares of the seeds (the machine's speed drifts over
the script's minutes): the reference of the engine's target (a warm run in at most 0.2x
SB3's).  SB3's PPO trains to its budget, so its time hardly depends on the seed, and each
ratio is to its mean over those seeds.  Prints, per seed, the whole wall time, where
training ended (the stop at spec or the budget), the final and picked models' protocol
passes, and the ratio.
"""

from __future__ import annotations

import argparse
import re
import statistics
import tempfile
from pathlib import Path

from bench_jax_cache import run_logged

from agents.training.grammar import parse_seeds


def _ended(log: str) -> str:
    m = re.search(r"training stopped at (\d+) steps", log)
    if m:
        return f"stopped at {int(m.group(1)):,}"
    m = re.search(r"training ran to its budget, (\d+) steps", log)
    return f"budget {int(m.group(1)):,}" if m else "?"


def _passes(log: str, which: str) -> str:
    m = re.search(r"\| \w+ \(" + which + r"[^|]*\|[^|]*\|(?:[^|]*\|){4} (\d+)/(\d+) \|", log)
    return f"{m.group(1)}/{m.group(2)}" if m else "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--sb3-seeds", default="0,7")
    args = ap.parse_args()
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        ap.error(str(exc))
    try:
        sb3_seeds = parse_seeds(args.sb3_seeds)
    except ValueError as exc:
        ap.error(str(exc).replace("--seeds", "--sb3-seeds", 1))
    with tempfile.TemporaryDirectory() as tmp:
        home, out = Path(tmp) / "home", Path(tmp) / "runs"
        first = run_logged(home, out, seeds[0], None, cache=True)
        print(f"cache filled by seed {seeds[0]}'s first run: {first[0]:.1f} s (compiling {first[1]:.1f} s)")
        rows, sb3 = [], {}
        # SB3's runs spread among the seeds' (one before the first, the others after equal shares of them), so
        # that the reference is taken across the script's minutes, not after them (the machine's speed drifts)
        due: dict[int, list[int]] = {}
        for i, s in enumerate(sb3_seeds):
            due.setdefault(i * len(seeds) // len(sb3_seeds), []).append(s)
        for k, s in enumerate(seeds):
            for r in due.get(k, []):
                sb3[r] = run_logged(home, out, r, None, cache=True, sb3=True)[0]
                print(f"  SB3 PPO seed {r}: {sb3[r]:.1f} s", flush=True)
            wall, compile_s, log = run_logged(home, out, s, None, cache=True)
            rows.append((s, wall, compile_s, _ended(log), _passes(log, "final model"), _passes(log, "best_model")))
            print(f"  seed {s}: {wall:.1f} s", flush=True)
    ref = statistics.mean(sb3.values())
    print("\nhalfquad train --engine jax --seed S, each a cold process with the cache warm")
    print(f"  {'seed':>4} | {'whole run':>9} | {'compile':>7} | {'training ended':<20} | final | picked | / SB3")
    for s, wall, compile_s, ended, final, picked in rows:
        ratio = wall / ref
        print(f"  {s:>4} | {wall:7.1f} s | {compile_s:5.1f} s | {ended:<20} | {final:>5} | {picked:>6} | {ratio:.2f}x")
    walls = [r[1] for r in rows]
    print(
        f"  median {statistics.median(walls):.1f} s, range {min(walls):.1f} to {max(walls):.1f} s; "
        f"median / SB3's mean {statistics.median(walls) / ref:.2f}x (target 0.2x)"
    )
    print("SB3 PPO (--algo ppo --learners 1), whole run: " + ", ".join(f"seed {s} {w:.1f} s" for s, w in sb3.items()))


if __name__ == "__main__":
    main()
