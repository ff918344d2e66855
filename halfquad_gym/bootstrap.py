"""How sure an identification is: the bootstrap of :func:`~halfquad_gym.identify.fit_all`.

The identified plant is measured again ``n`` times in simulation, with the noise
measured in the recordings, and fitted each time; the spread of those fits gives every
identified field a basic bootstrap interval (``halfquad identify --bootstrap N``).  A
residual ratio per experiment flags recordings that the model cannot describe.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .identify import EXPERIMENTS, estimated_fields, first_on, fit_all, fitted_plant, rest_bias
from .params import AeroParams, field_checks
from .recording import simulate_batch
from .traces import Trace

__all__ = ["bootstrap", "white_noise"]


def _basic_interval(x: float, q: np.ndarray, level: float) -> tuple[float, float]:
    """The basic bootstrap interval of estimate ``x`` from replicates ``q``: ``[2 x - q_hi, 2 x - q_lo]``."""
    lo_q, hi_q = np.quantile(q, [(1 - level) / 2, (1 + level) / 2])
    return 2 * x - float(hi_q), 2 * x - float(lo_q)


def _inverse(v: Any) -> Any:
    """``1 / v``, and 0 for 0 (a roll-off voltage of 0 means linear thrust, V0 = infinity)."""
    v = np.asarray(v, dtype=float)
    out = np.divide(1.0, v, out=np.zeros_like(v), where=v > 0)
    return float(out) if out.ndim == 0 else out


def _residuals(traces: Sequence[Sequence[Trace]], params: Sequence[AeroParams]) -> list[list[np.ndarray]]:
    """``[i][j]``: the rate of ``traces[i][j]`` (less its rest bias) minus plant ``params[j]``'s noise-free
    answer to the same voltages, rad/s."""
    clean = [replace(p, gyro_noise_std=0.0, gyro_bias_std=0.0) for p in params]
    out = []
    for row in traces:
        first = row[0]
        sims = simulate_batch(first.voltage[:-1], clean, dt=float(np.median(np.diff(first.t))))
        out.append([tr.rate() - rest_bias(tr, first_on(tr)) - sim.rate() for tr, sim in zip(row, sims, strict=True)])
    return out


def _rms(res: list[list[np.ndarray]], j: int) -> float:
    """The rms of plant ``j``'s residuals over every trace."""
    return math.sqrt(sum(float(r[j] @ r[j]) for r in res) / sum(r[j].size for r in res))


def white_noise(residuals: Sequence[np.ndarray]) -> float:
    """The white noise in residual series, rad/s: a robust std of their sample-to-sample changes, over sqrt 2.

    The median absolute deviation (times 1.4826) ignores the few large changes where
    the model's stick-slip events fall a sample apart from the recording's, and the
    difference ignores slow model error; what is left is the sensor's own noise
    (the gyro's, or the quantisation of an encoder-derived rate), moving or at rest.
    """
    d = np.concatenate([np.diff(r) for r in residuals])
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def bootstrap(
    traces: Mapping[str, Sequence[Trace]],
    base: AeroParams,
    results: Mapping[str, Mapping[str, Any]] | None = None,
    n: int = 100,
    level: float = 0.95,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Confidence intervals of every identified field, by a parametric bootstrap.

    The identified plant (:func:`fitted_plant` of ``results``) is measured again ``n``
    times in simulation: each recorded experiment's own voltage program, on that plant,
    with the rate's noise measured in the recordings (:func:`white_noise` of their
    differences from the plant's answer) and the plant's encoder.  Every replicate goes through the same chain of fits
    (:func:`fit_all`).  A field's interval is the basic bootstrap interval
    ``[2 x - q_hi, 2 x - q_lo]`` of its replicates ``q`` (the ``(1 -+ level) / 2``
    quantiles), which corrects for the estimator's own bias; static friction's is
    widened by half a staircase step, the resolution that noise does not reveal.  Each
    end is kept within the field's allowed range.

    The intervals cover the sensor noise and the estimators' bias and spread on a plant
    of the model's form, not a plant the model cannot describe.  ``residual_ratio``
    checks that, per experiment: the rms difference between the recordings and the
    identified plant's noise-free answer to their voltages, over its median among the
    replicates (each against the plant fitted to it).  Near 1 the recordings look like
    the model plus noise; well above 1 (``model_mismatch``: above 2) they differ from
    the model by more than noise, and the intervals are too narrow.

    Parameters
    ----------
    traces : mapping of str to list of Trace
        The recorded (or simulated) experiments, as :func:`fit_all` takes them.
    base : AeroParams
        The plant the identification started from (``Jy`` and the unidentified fields).
    results : mapping, optional
        :func:`fit_all`'s estimates on ``traces`` (computed if not given).
    n : int
        Replicates (at least 10).
    level : float
        Confidence level, in (0, 1).
    seed : int
        Seed of the replicates' sensor noise.
    progress : callable, optional
        ``progress(done, n)`` after each replicate's fit.

    Returns
    -------
    dict
        ``fields``: per identified field ``{"value", "lo", "hi", "std"}``; ``level``;
        ``replicates`` (fits that succeeded) and ``failed``; ``gyro_noise_std`` (the
        noise the replicates used, rad/s); ``residual_ratio`` per experiment; and
        ``model_mismatch`` (the experiments whose ratio exceeds 2).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 10:
        raise ValueError(f"n must be an integer of at least 10 replicates, got {n!r}")
    if not (isinstance(level, (int, float)) and 0.0 < level < 1.0):
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    results = fit_all(traces, base) if results is None else results
    plant = fitted_plant(base, results)
    kinds = [k for k in EXPERIMENTS if k in traces]
    measured = {k: _residuals([[tr] for tr in traces[k]], [plant]) for k in kinds}
    noise = white_noise([r[0] for k in kinds for r in measured[k]])
    sim = replace(plant, gyro_noise_std=noise)
    # every recorded trace, simulated n times on the identified plant in one batch
    replicas: dict[str, list[list[Trace]]] = {}
    for j, kind in enumerate(kinds):
        per_trace = []
        for i, tr in enumerate(traces[kind]):
            dt, key = float(np.median(np.diff(tr.t))), seed + 1000 * j + i
            start = None
            if tr.gyro is None and sim.encoder_counts > 0:
                # the recording's rate came from its encoder, and so does the replicate's: its noise is the
                # quantisation, which depends on where within a count the yaw started; so each replicate
                # starts at its own uniform fraction of a count
                count = 2.0 * math.pi / sim.encoder_counts
                start = np.random.default_rng([key, 1]).uniform(0.0, count, n)
            sims = simulate_batch(tr.voltage[:-1], [sim] * n, dt=dt, seed=key, start_yaw=start)
            if tr.gyro is None:  # the replicate's rate from its encoder's yaw, from 0 as the recording's
                sims = [Trace(s.t, s.voltage, s.yaw - s.yaw[0], None) for s in sims]
            per_trace.append(sims)
        replicas[kind] = per_trace
    names = list(estimated_fields(results))
    refits: list[AeroParams] = []  # the plant fitted to each replicate that could be fitted
    kept: list[int] = []  # and which replicate it was
    for b in range(n):
        try:
            r = fit_all({kind: [sims[b] for sims in per] for kind, per in replicas.items()}, base)
        except ValueError:
            pass
        else:
            refits.append(fitted_plant(base, r))
            kept.append(b)
        if progress is not None:
            progress(b + 1, n)
    failed = n - len(refits)
    if len(refits) < n / 2:
        raise ValueError(
            f"{failed} of {n} bootstrap replicates could not be fitted: the identified plant does not reproduce "
            "the experiments it was fitted to; check the traces (halfquad identify --plot)"
        )
    ranges = {name: (lo, hi) for name, lo, hi, *_ in field_checks()}
    out_fields: dict[str, dict[str, float]] = {}
    for f in names:
        x, q = float(getattr(plant, f)), np.array([getattr(p, f) for p in refits])
        if f == "thrust_rolloff":  # 0 means linear, an infinite V0: the interval is that of 1/V0
            lo, hi = _basic_interval(_inverse(x), _inverse(q), level)
            lo, hi = _inverse(max(hi, 0.0)), (_inverse(lo) if lo > 0 else math.inf)
            lo, hi = (0.0, 0.0) if x == 0.0 else (lo, hi)
        else:
            lo, hi = _basic_interval(x, q, level)
        if f == "static_friction":
            half = float(results["friction"].get("static_friction_resolution", 0.0))
            lo, hi = lo - half, hi + half
        a, z = ranges[f]
        out_fields[f] = {"value": x, "lo": min(max(lo, a), x), "hi": max(min(hi, z), x), "std": float(np.std(q))}
    ratio = {}
    for kind, per in replicas.items():
        alone = _residuals([[sims[b] for b in kept] for sims in per], refits)
        ratio[kind] = _rms(measured[kind], 0) / max(float(np.median([_rms(alone, j) for j in range(len(kept))])), 1e-12)
    return {
        "fields": out_fields,
        "level": float(level),
        "replicates": len(refits),
        "failed": failed,
        "gyro_noise_std": float(sim.gyro_noise_std),
        "residual_ratio": ratio,
        "model_mismatch": sorted(k for k, v in ratio.items() if v > 2.0),
    }
