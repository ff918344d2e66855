"""Record, identify, train, run back: the learned way back to the device, on a simulated card.

The card (``--card``, a profile file) stands in for a user's Aero: a plant that no
profile has.  The script identifies it once, as a user would (``halfquad identify
--experiment all --hardware ... --save-profile``, with bootstrap intervals), then for
each seed trains on the identified profile (``python train.py --profile``: every
episode draws the identified fields within their intervals) and plays on the card:

* the run's ``best_model.zip`` (picked on the identified profile, never on the card);
* its final ``model.zip``;
* LQI designed on the identified profile, and the shipped agent (trained on ``lab``).

It prints the ``lab_square`` scores of every policy and seed, and how many seeds pass.

    python benchmarks/bench_loop.py [--card docs/loop/card_aero.json] [--algo ppo]
                                    [--timesteps 400000] [--seeds 0 1 2 3 4] [--out DIR]
"""

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from agents.cli import main

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = str(ROOT / "agents" / "pretrained" / "best_model.zip")
KEYS = ("peak_time_s", "overshoot_pct", "steady_state_error_deg", "saturated_time_s")


def run_on_card(policy: str, profile: str, card: list[str], out: Path) -> dict:
    """``halfquad run`` on the simulated card; the lab_square record."""
    if main(["run", "--policy", policy, "--profile", profile, *card, "--csv", f"{out}.csv", "--json", f"{out}.json"]):
        raise RuntimeError(f"halfquad run --policy {policy} failed")
    (rec,) = json.loads(Path(f"{out}.json").read_text())["records"]
    return rec


def row(name: str, rec: dict) -> str:
    t_p, po, e_ss, sat = (rec[k] for k in KEYS)
    return f"| {name} | {t_p:.2f} | {po:.1f} | {e_ss:.2f} | {sat:.2f} | {'pass' if rec['passed'] else 'FAIL'} |"


def main_bench() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--card", default=str(ROOT / "docs" / "loop" / "card_aero.json"), help="the card's plant")
    ap.add_argument("--algo", default="ppo")
    ap.add_argument("--timesteps", type=int, default=400000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--bootstrap", type=int, default=100)
    ap.add_argument("--eval-freq", type=int, default=20000)
    ap.add_argument("--out", help="keep the runs here (default: a temporary directory)")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        card = ["--hardware", "--simulated-card", "--virtual-clock", "--card-profile", args.card]
        prof = str(out / "my_aero.json")
        print(f"identifying the card's plant ({args.card}) ...", flush=True)
        if main(["identify", "--experiment", "all", *card, "--bootstrap", str(args.bootstrap), "--save-profile", prof]):
            sys.exit("identify failed")
        with open(out / "baselines.log", "w") as f, contextlib.redirect_stdout(f):
            recs = {
                "lqi": run_on_card("lqi", prof, card, out / "lqi"),
                "shipped": run_on_card(SHIPPED, prof, card, out / "shipped"),
            }
        lines = []
        for seed in args.seeds:
            t0 = time.time()
            runs = out / f"runs_{seed}"
            log = out / f"seed_{seed}.log"
            with open(log, "w") as f, contextlib.redirect_stdout(f):  # the scorecards; evaluations go to stderr
                train = ["train", "--algo", args.algo, "--profile", prof, "--timesteps", str(args.timesteps)]
                if main(
                    [
                        *train,
                        "--seed",
                        str(seed),
                        "--eval-freq",
                        str(args.eval_freq),
                        "--out",
                        str(runs),
                        "--no-progress",
                    ]
                ):
                    sys.exit(f"training seed {seed} failed (see {log})")
                (run_dir,) = runs.iterdir()
                for kind in ("best_model", "model"):
                    recs[f"{kind} seed {seed}"] = rec = run_on_card(
                        str(run_dir / f"{kind}.zip"), prof, card, out / kind
                    )
                    lines.append(row(f"{args.algo} {kind}.zip, seed {seed}", rec))
            print(f"seed {seed}: {time.time() - t0:.0f} s", flush=True)
        print(
            f"\nlab_square on the simulated card {Path(args.card).name}, after identify and "
            f"{args.algo} x {args.timesteps} steps on the identified profile:\n"
        )
        print("| policy | t_p (s) | PO (%) | e_ss (deg) | t_sat (s) | specs |")
        print("|---|---|---|---|---|---|")
        print(row("LQI designed on the identified profile", recs["lqi"]))
        print(row("shipped agent (trained on lab)", recs["shipped"]))
        print("\n".join(lines))
        for kind in ("best_model", "model"):
            n = sum(recs[f"{kind} seed {s}"]["passed"] for s in args.seeds)
            print(f"{kind}.zip passes every spec on the card for {n} of {len(args.seeds)} seeds")


if __name__ == "__main__":
    main_bench()
