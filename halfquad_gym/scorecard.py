"""The scorecard: the records of a suite's run, scored from its recorded series, with JSON, Markdown and CSV forms.

:mod:`halfquad_gym.benchmark` runs the suites; this module turns what a run recorded
(:class:`Series`) into records (:func:`score_series`) and holds them (:class:`Scorecard`).

Each record holds the test name, the profile, the draw (the index of its plant among a
randomised profile's seeded draws, ``None`` on a profile's one plant; 0.4 named it
``plant``), the time of the scored
step (``step_time_s``) and its setpoint (``setpoint_deg``), the metrics of
:func:`halfquad_gym.metrics.step_metrics` (``peak_time_s``, ``overshoot_pct``,
``steady_state_error_deg``, ``rise_time_s``, ``settling_time_s``,
``saturated_time_s``, ``iae``, ``max_abs_voltage``) and ``passed``, and for a step the
time-optimal limit of its plant (``time_optimal_s``, :func:`~halfquad_gym.limits.time_optimal`)
with the peak time's ratio to it (``peak_time_ratio``, at least 1 up to a sample for every
controller that reaches the setpoint: physics allows no less).
"""

from __future__ import annotations

import csv
import functools
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .fileio import atomic_write_text, to_json
from .limits import time_optimal
from .metrics import (
    LAB_SPECS,
    StepMetrics,
    TrackingMetrics,
    rejection_metrics,
    spec_text,
    step_metrics,
    tracking_metrics,
)
from .params import AeroParams
from .suites import PROTOCOL_VERSION, BenchTest

__all__ = ["Scorecard", "RunSettings", "Series", "score_series", "score_recording", "MIN_SCORED_S"]

#: an episode's setpoint stretch shorter than this is not scored, s (the peak-time spec)
MIN_SCORED_S = 2.0


@dataclass
class Scorecard:
    """Records of one protocol run, with the time series when recorded."""

    policy: str
    profile: str
    dt: float
    records: list[dict[str, Any]]
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    #: the plant's voltage limit, V (for plots)
    voltage_limit: float = LAB_SPECS.voltage_limit

    @property
    def n_passed(self) -> int:
        return sum(bool(r["passed"]) for r in self.records)

    def summary(self) -> dict[str, Any]:
        """Pass count and mean IAE."""
        return {
            "policy": self.policy,
            "profile": self.profile,
            "passed": self.n_passed,
            "tests": len(self.records),
            "mean_iae": float(np.mean([r["iae"] for r in self.records])) if self.records else math.nan,
        }

    def to_json(self) -> str:
        data = {
            "protocol_version": PROTOCOL_VERSION,
            "policy": self.policy,
            "profile": self.profile,
            "dt": self.dt,
            "specs": LAB_SPECS.__dict__,
            "summary": self.summary(),
            "records": self.records,
        }
        return to_json(data)

    def save_json(self, path: str | Path) -> None:
        """Write the scorecard as JSON, atomically."""
        atomic_write_text(path, self.to_json())

    def to_markdown(self, title: bool = True, suite: str | None = None) -> str:
        """A table, one row per test, with each spec's pass or fail (the columns of the suite's kind),
        under a heading naming the policy and the profile, and ``suite`` where given."""
        named = "" if not suite else (": the protocol" if suite == "protocol" else f": the {suite} suite")
        heading = f"### {self.policy} on `{self.profile}`{named}"
        lines = [heading, ""] if title else []
        if self.records and all("recovery_time_s" in r for r in self.records):
            lines += self._table(
                "| test | max deviation (deg) | recovery (s) | t_sat (s) | max V | IAE | pass |",
                lambda r, mark: (
                    f"{r['max_deviation_deg']:.2f}{mark('deviation')} (<= {r['deviation_bound_deg']:g}) | "
                    f"{r['recovery_time_s']:.2f}{mark('recovery')}"
                ),
            )
        elif self.records and all("lag_s" in r for r in self.records):
            lines += self._table(
                "| test | rms error (deg) | max error (deg) | lag (s) | t_sat (s) | max V | IAE | pass |",
                lambda r, mark: (
                    f"{r['rms_error_deg']:.2f}{mark('tracking')} | {r['max_error_deg']:.2f} | {r['lag_s']:.3f}"
                ),
            )
        else:
            lines += self._step_table()
        s = self.summary()
        lines += ["", f"{s['passed']}/{s['tests']} tests pass every spec; mean IAE {s['mean_iae']:.3f} rad s."]
        return "\n".join(lines)

    def _table(self, header: str, cells: Any) -> list[str]:
        """Rows of ``header``'s table: the test, ``cells(record, mark)``, then the voltage, IAE and verdict."""
        lines = [header, "|" + "---|" * header.count(" | ") + "---|"]
        for r in self.records:
            name = r["test"] + (f" #{r['draw']}" if r.get("draw") is not None else "")

            def mark(check: str, r: dict[str, Any] = r) -> str:
                return "" if r.get(f"pass_{check}", True) else " ✗"

            lines.append(
                f"| {name} | {cells(r, mark)} | {r['saturated_time_s']:.2f}{mark('voltage')} | "
                f"{r['max_abs_voltage']:.1f} | {r['iae']:.3f} | {'pass' if r['passed'] else 'FAIL'} |"
            )
        return lines

    def _step_table(self) -> list[str]:
        def cells(r: dict[str, Any], mark: Any) -> str:
            if "rms_error_deg" in r:  # a moving setpoint: the rms error in the e_ss column
                return f"- | - | - | rms {r['rms_error_deg']:.2f}{mark('tracking')}"
            po = spec_text("overshoot_pct", r["overshoot_pct"]) + mark("PO")
            return (
                f"{r['peak_time_s']:.2f}{mark('t_p')} | {r['peak_time_ratio']:.2f} | {po} | "
                f"{r['steady_state_error_deg']:.2f}{mark('e_ss')}"
            )

        return self._table("| test | t_p (s) | t_p/t* | PO (%) | e_ss (deg) | t_sat (s) | max V | IAE | pass |", cells)

    def save_markdown(self, path: str | Path) -> None:
        """Write :meth:`to_markdown`, atomically."""
        atomic_write_text(path, self.to_markdown() + "\n")

    def save_csv(self, path: str | Path) -> None:
        """The recorded time series (t, reference, yaw, gyro, voltage per test), atomically."""
        if not self.series:
            raise ValueError("this scorecard has no time series; run the protocol with record=True")
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["test", "draw", "t", "reference", "yaw", "gyro", "voltage"])
        s = self.series
        for j, rec in enumerate(self.records):
            for k in range(s["t"].size):
                w.writerow(
                    [
                        rec["test"],
                        "" if rec.get("draw") is None else rec["draw"],
                        f"{s['t'][k]:.6g}",
                        f"{s['reference'][j, k]:.9g}",
                        f"{s['yaw'][j, k]:.9g}",
                        f"{s['gyro'][j, k]:.9g}",
                        f"{s['voltage'][j, k]:.6g}",
                    ]
                )
        atomic_write_text(path, buf.getvalue())


@dataclass(frozen=True)
class RunSettings:
    """How a suite runs, whatever its tests: the name on the scorecard, the run's seed (of every
    episode's streams, :func:`~halfquad_gym.streams.episode_seed`), whether the scorecard keeps the
    time series, and whether ``predict`` is deterministic."""

    name: str = "policy"
    seed: int = 0
    record: bool = True
    deterministic: bool = True


class Series:
    """The recorded time series of a protocol run, one row per test."""

    def __init__(self, n: int, steps: int) -> None:
        self.yaw = np.empty((n, steps + 1))
        self.ref = np.empty((n, steps + 1))
        self.gyro = np.empty((n, steps + 1))
        self.volt = np.zeros((n, steps + 1))
        self.steps = steps

    def take(self, rows: slice) -> Series:
        """The series of some of the rows (views of these arrays)."""
        part = Series.__new__(Series)
        part.yaw, part.ref, part.gyro, part.volt = self.yaw[rows], self.ref[rows], self.gyro[rows], self.volt[rows]
        part.steps = self.steps
        return part

    def record(self, k: int, info: dict[str, Any], obs: np.ndarray, row: Any = slice(None)) -> None:
        """Sample ``k`` of ``row`` (all rows by default); the voltage of step k is held from t_(k-1)."""
        self.yaw[row, k], self.ref[row, k] = info["yaw"], info["reference"]
        self.gyro[row, k] = np.asarray(obs)[..., 1]
        if k > 0:
            self.volt[row, k - 1] = info["voltage"]
        if k == self.steps:
            self.volt[row, k] = self.volt[row, k - 1]


@functools.lru_cache(maxsize=4096)
def _limit(params: AeroParams, distance: float) -> float:
    """The time-optimal limit of a step (cached: the randomised protocol asks for the same ones again)."""
    return time_optimal(params, distance)


#: the step metrics a tracking record leaves at NaN (it has no single step)
_STEP_ONLY = tuple(f.name for f in fields(StepMetrics) if f.name not in {g.name for g in fields(TrackingMetrics)})


def score_series(
    run: RunSettings,
    profile: str,
    dt: float,
    rows: Sequence[tuple[BenchTest, int | None]],
    series: Series,
    vmax: float,
    params: Sequence[AeroParams],
) -> Scorecard:
    """Score every row's recorded response with :func:`~halfquad_gym.metrics.step_metrics`, and its
    peak time against the time-optimal limit of its plant (``params``, one per row; a row is its test and draw)."""
    t = np.arange(series.steps + 1) * dt
    records = []
    for j, (test, draw) in enumerate(rows):
        m = (t >= test.step_time - 1e-9) & (t <= test.end_time + 1e-9)
        rec: dict[str, Any] = {
            "test": test.name,
            "profile": profile,
            "draw": draw,
            "step_time_s": test.step_time,
            "setpoint_deg": math.degrees(test.r1),
        }
        if test.kind == "track":
            rec["setpoint_deg"] = math.nan  # a moving setpoint
            rec.update({k: math.nan for k in _STEP_ONLY})
            rec.update(
                tracking_metrics(
                    t[m], series.yaw[j, m], series.ref[j, m], u=series.volt[j, m], voltage_limit=vmax
                ).as_dict()
            )
        elif test.kind == "reject":
            rec.update({k: math.nan for k in _STEP_ONLY})
            rec.update(
                rejection_metrics(
                    t[m],
                    series.yaw[j, m],
                    test.r1,
                    series.volt[j, m],
                    recover_from=test.recover_from,
                    deviation_bound_deg=test.deviation_bound_deg,
                    voltage_limit=vmax,
                ).as_dict()
            )
        else:
            rec.update(
                step_metrics(
                    t[m] - test.step_time, series.yaw[j, m], test.r0, test.r1, u=series.volt[j, m], voltage_limit=vmax
                ).as_dict()
            )
        limit = _limit(params[j], test.r1 - test.r0) if test.kind == "step" else math.nan
        rec["time_optimal_s"] = limit
        rec["peak_time_ratio"] = rec["peak_time_s"] / limit if limit > 0 else math.nan
        records.append(rec)
    data = {"t": t, "yaw": series.yaw, "reference": series.ref, "gyro": series.gyro, "voltage": series.volt}
    return Scorecard(run.name, profile, dt, records, data if run.record else {}, vmax)


def score_recording(
    run: RunSettings,
    profile: str,
    dt: float,
    reference: ArrayLike,
    yaw: ArrayLike,
    voltage: ArrayLike,
    initial_yaw: float,
    params: AeroParams,
    gyro: ArrayLike | None = None,
) -> Scorecard:
    """Score one recorded episode as :func:`~halfquad_gym.benchmark.run_episode` does: every setpoint change one step.

    ``reference``, ``yaw`` and ``voltage`` (and ``gyro``) hold one value a period from the
    episode's start (the voltage at sample k is held over the period after it), and
    ``initial_yaw`` is the schedule's level before its first sample.  The same scoring
    serves a record kept elsewhere: a simulated card's true yaw
    (:func:`~halfquad_gym.hardware.card_record.episode_truth`), or a CSV from a device.
    """
    r = np.asarray(reference, dtype=float)
    y, u = np.asarray(yaw, dtype=float), np.asarray(voltage, dtype=float)
    g = None if gyro is None else np.asarray(gyro, dtype=float)
    n = r.size
    if not (y.size == u.size == n) or (g is not None and g.size != n):
        sizes = f"{n}, {y.size}, {u.size}" + ("" if g is None else f", {g.size}")
        raise ValueError(f"reference, yaw, voltage (and gyro) must hold one value a sample, got {sizes}")
    changes = [0, *(np.flatnonzero(np.abs(np.diff(r)) > 1e-12) + 1).tolist()]
    tests = []
    ends = [*changes[1:], n]
    for i, (k, k_end) in enumerate(zip(changes, ends, strict=True)):
        r0 = float(initial_yaw) if i == 0 else float(r[k - 1])
        if abs(float(r[k]) - r0) <= 1e-9 or (k_end - k) * dt < MIN_SCORED_S - 1e-9:
            continue  # no step (lab_square's first half, at its starting level), or too short to score
        name_k = f"step@{k * dt:g}s"
        tests.append(BenchTest(name_k, None, r0, k * dt, r0, float(r[k]), end_time=k_end * dt))
    series = Series(max(len(tests), 1), n - 1)
    series.yaw[:], series.ref[:], series.volt[:] = y, r, u
    series.gyro[:] = np.nan if g is None else g
    rows = [(x, None) for x in tests]
    return score_series(run, profile, dt, rows, series, float(params.voltage_limit), [params] * len(rows))
