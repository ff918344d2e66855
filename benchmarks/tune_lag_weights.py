"""How the lag-aware LQR/LQI defaults were chosen: a seeded random search on validation plants.

The designs with a rotor lag (``baselines.lqr.LAG_LQR_Q``, ``LAG_LQI_Q``, ``LAG_LQ_R``) were
chosen here on the validation suite of ``aero2`` (its nominal plant and three plants of
``aero2-randomized``: :func:`halfquad_gym.benchmark.run_validation`), never on the scored
protocol.  The LQI weights are shared by ``lqi``, ``kalman-lqi`` and ``mpc``, so each LQI
candidate is ranked on the three together: validation tests passed, then the lower mean IAE.
The candidates are the weights the issue reported working, then log-uniform draws around
them (seed 0).  It prints the ranking; the protocol is not run.

python benchmarks/tune_lag_weights.py [--draws 24]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines import KalmanLQI, LQIController, LQRController, MPCController
from baselines.kalman import design_kalman
from baselines.lqr import design_lqi, design_lqr
from baselines.mpc import design_mpc
from halfquad_gym.benchmark import run_validation
from halfquad_gym.params import get_profile

DT = 0.02
PROFILE = "aero2"
#: log-uniform search ranges of the free weights
LQI_RANGES = {"z": (0.5, 8.0), "e": (100.0, 1600.0), "rate": (0.25, 4.0), "R": (0.03, 0.3)}
LQR_RANGES = {"e": (100.0, 1600.0), "rate": (0.25, 4.0), "R": (0.03, 0.3)}


def draws(ranges: dict[str, tuple[float, float]], n: int, seed: int = 0) -> list[dict[str, float]]:
    """``n`` log-uniform draws over ``ranges``."""
    rng = np.random.default_rng(seed)
    return [{k: float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) for k, (lo, hi) in ranges.items()} for _ in range(n)]


def score(policy: object) -> tuple[int, float]:
    """Validation tests passed and mean IAE."""
    s = run_validation(policy, PROFILE, DT).summary()  # type: ignore[arg-type]
    return int(s["passed"]), float(s["mean_iae"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=24, help="random candidates besides the first (default 24)")
    args = ap.parse_args()
    p = get_profile(PROFILE).nominal
    t0 = time.perf_counter()

    rows = []
    for w in [{"z": 2.0, "e": 400.0, "rate": 1.0, "R": 0.1}, *draws(LQI_RANGES, args.draws)]:
        q, r = (w["z"], w["e"], w["rate"], 0.0), w["R"]
        d = design_lqi(p, Q=q, R=r)
        per = [
            score(LQIController(d, DT, p)),
            score(KalmanLQI(d, design_kalman(DT, p), p)),
            score(MPCController(design_mpc(DT, p, Q=q, R=r), p)),
        ]
        rows.append((sum(x[0] for x in per), -sum(x[1] for x in per) / 3, q, r, per))
    rows.sort(key=lambda x: (x[0], x[1]), reverse=True)
    n_val = len(run_validation(LQIController(design_lqi(p), DT, p), PROFILE, DT, record=False).records)
    print(f"LQI weights on the validation of '{PROFILE}' ({n_val} tests each for lqi, kalman-lqi, mpc):")
    for passed, neg_iae, q, r, per in rows[:8]:
        print(
            f"  Q = diag({', '.join(f'{v:.3g}' for v in q)}), R = {r:.3g}: {passed}/{3 * n_val} "
            f"(lqi {per[0][0]}, kalman-lqi {per[1][0]}, mpc {per[2][0]}), mean IAE {-neg_iae:.4f}"
        )

    lqr_rows = []
    for w in [{"e": 400.0, "rate": 1.0, "R": 0.1}, *draws(LQR_RANGES, args.draws, seed=1)]:
        q, r = (w["e"], w["rate"], 0.0), w["R"]
        passed, iae = score(LQRController(design_lqr(p, Q=q, R=r), p, DT))
        lqr_rows.append((passed, -iae, q, r))
    lqr_rows.sort(key=lambda x: (x[0], x[1]), reverse=True)
    print(f"LQR weights on the validation of '{PROFILE}' ({n_val} tests):")
    for passed, neg_iae, q, r in lqr_rows[:5]:
        print(f"  Q = diag({', '.join(f'{v:.3g}' for v in q)}), R = {r:.3g}: {passed}/{n_val}, mean IAE {-neg_iae:.4f}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
