"""How the stop at spec's rule was chosen: every rule replayed on the evaluations of runs trained to their budget.

Train the default recipe to its budget on the tuning seeds, then give their run
directories here:

    python train.py --seeds 100-109 --no-stop --out runs/stop_sb3                    # SB3's SAC, one after another
    halfquad train --engine jax --seeds 100-109 --no-stop --out runs/stop_jax        # the JAX engine's PPO
    python benchmarks/tune_stop_rule.py runs/stop_sb3 runs/stop_jax

A run that had stopped at evaluation ``i`` would have learned exactly what it learned up
to there, so its ``evaluations.json`` tells what each rule hands back: the final model is
the evaluation the rule stops at (its protocol pass count is recorded there), and the
picked model is the best on validation up to it.  For each share of the validation's
tests (as a count of 52) and each number of evaluations in a row, it prints how many
runs' final and picked models pass 7/7, and their mean steps.  The rule is chosen on
these seeds; the reported ones (0 to 9) are measured afterwards with
``benchmarks/bench_seeds.py``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from agents.training.evaluations import StopRule, selection_score


def replay(history: list[dict[str, Any]], rule: StopRule) -> tuple[dict[str, Any], dict[str, Any]]:
    """The final and picked evaluations that ``rule`` would have handed back from ``history`` (not empty)."""
    if not history:
        raise ValueError("a run with no evaluations has nothing to replay")
    i = 0
    for i in range(len(history)):
        if rule.reached(history[: i + 1]):
            break
    upto = history[: i + 1]
    return upto[-1], max(upto, key=selection_score)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dirs", nargs="+", help="folders holding run directories trained with --no-stop")
    ap.add_argument("--counts", default="39,42,44,46,48", help="validation tests passed (of 52) to try")
    ap.add_argument("--after", default="1,2,3,4,5", help="evaluations in a row to try")
    args = ap.parse_args()
    for folder in args.dirs:
        runs = [h for p in sorted(Path(folder).rglob("evaluations.json")) if (h := json.loads(p.read_text()))]
        if not runs:
            raise SystemExit(f"{folder}: no evaluations.json below it")
        n = len(runs)
        tests = runs[0][0]["validation"]["tests"]
        to_budget = [replay(h, StopRule(0)) for h in runs]
        print(
            f"## {folder}: {n} runs; to the budget: final 7/7 on "
            f"{sum(f['passed'] == f['tests'] for f, _ in to_budget)}, picked on "
            f"{sum(p['passed'] == p['tests'] for _, p in to_budget)}"
        )
        afters = [int(a) for a in args.after.split(",")]
        print("| validation at spec | " + " | ".join(f"{k} in a row: final, picked, mean steps" for k in afters) + " |")
        print("|---|" + "---|" * len(afters))
        for count in (int(c) for c in args.counts.split(",")):
            cells = []
            for k in afters:
                got = [replay(h, StopRule(k, count / tests)) for h in runs]
                final = sum(f["passed"] == f["tests"] for f, _ in got)
                picked = sum(p["passed"] == p["tests"] for _, p in got)
                steps = sum(f["timesteps"] for f, _ in got) / n
                cells.append(f"{final}, {picked}, {steps / 1000:.0f} k")
            print(f"| >= {count} of {tests} | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
