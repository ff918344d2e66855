"""Calibration of the ``lab`` profile against the guide's hardware run (Fig. 3.6).

It scores the guide's PD (a baseline) on the simulator, so it sits above both
:mod:`baselines` and :mod:`halfquad_gym`: ``halfquad identify --experiment calibrate``.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from typing import Any

import numpy as np

from baselines import make_baseline
from halfquad_gym.benchmark import run_protocol
from halfquad_gym.params import AeroParams, get_profile

__all__ = ["calibrate", "pd_lab_square", "CALIBRATION_TARGET", "CALIBRATION_START", "MODES"]

#: the guide's hardware run (Fig. 3.6) and the acceptance bands of the calibration
CALIBRATION_TARGET = {
    "steady_state_error_deg": (3.3, 0.5),
    "peak_time_s": (1.9, 0.2),
    "overshoot_pct": (0.0, 1.0),
}
#: starting point of the calibration fit: (Coulomb N m, static/Coulomb, roll-off V)
CALIBRATION_START = (0.012, 1.2, 12.0)
MODES = ("friction", "full")


def pd_lab_square(params: AeroParams, dt: float = 0.02) -> dict[str, Any]:
    """The ``lab_square`` record of the guide's PD on ``params``, through encoder and gyro."""
    card = run_protocol(make_baseline("pd", dt), profile="lab", params=params, dt=dt, steps_deg=(), record=False)
    return card.records[0]


def calibrate(
    base: AeroParams | None = None,
    mode: str = "friction",
    maxiter: int = 300,
    verbose: bool = False,
    progress: bool = False,
) -> tuple[AeroParams, dict[str, Any]]:
    """Fit the plant so the guide's PD reproduces the guide's hardware run (Fig. 3.6).

    The targets are those of the ``lab_square`` test under the guide's PD, measured
    through the encoder and gyro at 50 Hz: ``e_ss = 3.3 deg`` (it settles at 48.3 deg),
    ``t_p = 1.9 s`` and ``PO = 0 %``; the guide also notes that the motors saturate
    "only for a short instant".

    Parameters
    ----------
    base : AeroParams, optional
        Plant whose friction (and roll-off) are fitted; the ``lab`` profile by default.
    mode : {"friction", "full"}
        ``"friction"`` (what the ``lab`` profile uses): Coulomb and static friction, no
        thrust lag or roll-off, fitted to e_ss and PO.  The peak time stays at about
        1.46 s and the saturation at 0.44 s.
        ``"full"``: the Aero 2's rotor lag (0.165 s) kept, and Coulomb friction, the
        static/Coulomb ratio and a thrust roll-off voltage fitted to all three numbers.
        It matches t_p = 1.9 s too, but only by a plant so slow that the PD sits at the
        24 V limit for about 1 s, which contradicts the guide's "short instant" and
        leaves the linear designs unable to meet the 0.5 s saturation spec on 90 deg steps.
        Every mechanism we tried that delays the peak (lag, roll-off, dead zone) does
        the same, so ``lab`` keeps the friction fit; see the README.
    maxiter : int
        Nelder-Mead iterations.
    verbose, progress : bool
        Print every evaluation of the fit, or every tenth, to stderr.

    Returns
    -------
    params : AeroParams
        The fitted plant.
    metrics : dict
        Its ``lab_square`` record.
    """
    from scipy.optimize import minimize

    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    base = base if base is not None else get_profile("lab").nominal
    if mode == "friction":
        base = replace(base, thrust_lag=0.0, thrust_rolloff=0.0)
        targets = {k: CALIBRATION_TARGET[k] for k in ("steady_state_error_deg", "overshoot_pct")}
        start: tuple[float, ...] = CALIBRATION_START[:2]
    else:
        base = replace(base, thrust_lag=0.165)
        targets = CALIBRATION_TARGET
        start = CALIBRATION_START

    def plant(x: np.ndarray) -> AeroParams | None:
        fc, ratio = x[0], x[1]
        roll = x[2] if len(x) > 2 else 0.0
        if not (0 < fc < 0.2 and 1.0 <= ratio < 5 and (len(x) == 2 or 1.0 < roll < 200)):
            return None
        return replace(base, coulomb_friction=fc, static_friction=fc * ratio, thrust_rolloff=roll)

    evals = [0]

    def cost(x: np.ndarray) -> float:
        p = plant(x)
        if p is None:
            return 1e6
        r = pd_lab_square(p)
        c = sum(((r[k] - mu) / (sd / 5)) ** 2 for k, (mu, sd) in targets.items())
        evals[0] += 1
        if verbose or (progress and evals[0] % 10 == 0):
            print(
                f"  fit {evals[0]:4d}: " + "  ".join(f"{v:.5g}" for v in x) + f"  cost {c:.4g}",
                file=sys.stderr,
                flush=True,
            )
        return float(c)

    res = minimize(
        cost,
        np.array(start, dtype=float),
        method="Nelder-Mead",
        options={"maxiter": maxiter, "xatol": 1e-6, "fatol": 1e-4},
    )
    p = plant(res.x)
    if p is None:  # pragma: no cover - Nelder-Mead keeps to the feasible region from a feasible start
        raise RuntimeError(f"calibration left the feasible region at {res.x}")
    return p, pd_lab_square(p)
