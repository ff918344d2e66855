"""The worst gap between the host's periods on a real-time card, with 0 to 3 busy processes beside it.

python benchmarks/bench_period_gaps.py [--busy 0 1 2 3] [--experiment all] [--card-profile aero2] [--training]

Each round runs ``halfquad identify --experiment EXPERIMENT --hardware --simulated-card
--card-profile PROFILE`` in real time (the simulated card on the wall clock, as a device
is), with ``N`` processes beside it that spin a core each.  From the card's own record
(``--card-log``) it takes the writes of every armed stretch (between the watchdog's start
and its stop: a parked card waits for nothing) and prints the worst gap between two
writes, how many gaps pass 20 ms and 50 ms, whether the run completed, and whether the
watchdog (0.1 s) expired.  ``--training`` also runs a training beside them in each round
(``halfquad train``, SB3's SAC, one learner, stopped when the identification ends).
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

SPIN = "import itertools\nfor _ in itertools.count(): pass\n"


def armed_gaps(record: dict) -> list[float]:
    """The gaps between the host's consecutive calls that the card records (its motor writes, refused or not),
    within each armed stretch (from the watchdog's start to its stop), s."""
    host = [w["t"] for w in record["writes"].get("analog", [])]
    host += [e["t"] for e in record["events"] if e["event"] in ("write_refused", "watchdog_stop")]
    host.sort()
    spans, start = [], None
    for e in record["events"]:
        if e["event"] == "watchdog_start":
            start = e["t"]
        elif e["event"] == "watchdog_stop" and start is not None:
            spans.append((start, e["t"]))
            start = None
    gaps = []
    for a, b in spans:
        inside = [t for t in host if a <= t <= b]
        gaps += [y - x for x, y in zip(inside, inside[1:], strict=False)]
    return gaps


def one_round(busy: int, experiment: str, profile: str, tmp: Path, training: bool = False) -> dict:
    spinners = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(busy)]
    if training:  # a training that outlasts the identification, on one torch thread as the project's default
        train = [sys.executable, "-m", "agents.cli", "train", "--learners", "1", "--timesteps", "2000000"]
        train += ["--no-stop", "--no-progress", "--out", str(tmp / f"train-{busy}")]
        spinners.append(subprocess.Popen(train, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    log = tmp / f"card-{busy}.json"
    cmd = [
        sys.executable,
        "-m",
        "agents.cli",
        "identify",
        "--experiment",
        experiment,
        "--hardware",
        "--simulated-card",
        "--card-profile",
        profile,
        "--card-log",
        str(log),
    ]
    env = {**os.environ, "HALFQUAD_HOME": str(tmp / f"home-{busy}"), "OMP_NUM_THREADS": "1"}
    try:
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
    finally:
        for p in spinners:
            p.kill()
    record = json.loads(log.read_text())
    gaps = armed_gaps(record)
    expired = any(e["event"] == "watchdog_expired" for e in record["events"])
    return {
        "busy": busy,
        "ok": res.returncode == 0,
        "wall": wall,
        "writes": len(gaps) + 1,
        "worst": max(gaps),
        "over_20ms": sum(g > 0.02 for g in gaps),
        "over_50ms": sum(g > 0.05 for g in gaps),
        "expired": expired,
        "tail": res.stderr.strip().splitlines()[-1:] if res.returncode else [],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--busy", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--experiment", default="all")
    ap.add_argument("--card-profile", default="aero2")
    ap.add_argument("--training", action="store_true", help="a training beside the busy processes in each round")
    args = ap.parse_args()
    print(
        f"identify --experiment {args.experiment} --hardware --simulated-card --card-profile {args.card_profile}, "
        f"real time, {os.cpu_count()} cores" + (", a training beside it" if args.training else "")
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.busy:
            r = one_round(n, args.experiment, args.card_profile, Path(tmp), args.training)
            status = "completed" if r["ok"] else f"FAILED ({' '.join(r['tail'])[:120]})"
            beside = f"{n} busy" + (" and a training" if args.training else "")
            print(
                f"  {beside}: {status} in {r['wall']:.0f} s; {r['writes']} writes, worst gap "
                f"{1000 * r['worst']:.1f} ms, {r['over_20ms']} over 20 ms, {r['over_50ms']} over 50 ms"
                + ("; the watchdog expired" if r["expired"] else ""),
                flush=True,
            )


if __name__ == "__main__":
    main()
