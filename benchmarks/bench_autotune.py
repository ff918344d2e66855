"""The whole autotune loop in real time on simulated cards, stage by stage, against its 6-minute target.

python benchmarks/bench_autotune.py [--cards aero2 lab] [--engine auto] [--virtual-clock]

Each card runs ``halfquad autotune --hardware --simulated-card --card-profile CARD --out DIR``
in real time (the simulated card on the wall clock, as a device is), with the loop's
defaults.  It prints each stage's wall time from the loop's ``autotune.json``, each device
run's verdict on the program's readings and on the card's true yaw, and the whole loop's
time over the 6-minute target (the goal is 4).  ``--virtual-clock`` runs the card as fast
as it computes instead (the training's and the fits' share alone).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S, GOAL_S = 360.0, 240.0


def one_loop(card: str, engine: str, virtual: bool, tmp: Path) -> dict:
    out = tmp / card
    cmd = [sys.executable, "-m", "agents.cli", "autotune", "--hardware", "--simulated-card", "--card-profile", card]
    cmd += ["--engine", engine, "--out", str(out)] + (["--virtual-clock"] if virtual else [])
    env = {**os.environ, "HALFQUAD_HOME": str(tmp / "home"), "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        return {"ok": False, "wall": wall, "tail": res.stderr.strip().splitlines()[-3:]}
    state = json.loads((out / "autotune.json").read_text())
    report = json.loads((out / "report.json").read_text())
    return {"ok": True, "wall": wall, "stages": state["stages"], "runs": report["device_runs"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cards", nargs="+", default=["aero2", "lab"])
    ap.add_argument("--engine", default="auto", choices=("auto", "sb3", "jax"))
    ap.add_argument("--virtual-clock", action="store_true")
    args = ap.parse_args()
    clock = "the virtual clock" if args.virtual_clock else "real time"
    print(f"halfquad autotune on simulated cards, {clock}, engine {args.engine}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        for card in args.cards:
            r = one_loop(card, args.engine, args.virtual_clock, Path(tmp))
            if not r["ok"]:
                print(f"  {card}: FAILED after {r['wall']:.0f} s: {' / '.join(r['tail'])}")
                continue
            st = r["stages"]
            times = ", ".join(f"{s} {st[s]['seconds']:.1f} s" for s in st)
            total = sum(float(st[s]["seconds"]) for s in st)
            print(f"  {card}: {times}")
            verdicts = []
            for run in r["runs"]:
                true = run.get("true_yaw", {}).get("passed")
                verdicts.append(f"{run['name']} {'pass' if run['passed'] else 'FAIL'}/{'pass' if true else 'FAIL'}")
            print(f"    device runs (readings/true yaw): {', '.join(verdicts)}")
            print(
                f"    total {total:.1f} s ({total / 60:.1f} min; the process {r['wall']:.1f} s): "
                f"{total / TARGET_S:.2f}x the 6-minute target, {total / GOAL_S:.2f}x the 4-minute goal",
                flush=True,
            )


if __name__ == "__main__":
    main()
