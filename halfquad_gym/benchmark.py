"""Scoring: run any policy with ``predict`` through a suite, and its scorecard.

The suites themselves (the protocol's tests, the validation suite, the disturbance and
tracking suites, their plants and seeds) are :mod:`halfquad_gym.suites`, re-exported
here.  :func:`run_protocol`, :func:`run_validation` and :func:`run_suite` run every test
of a suite at once through the vector environment (or one by one through a single env),
and :class:`Scorecard` holds the records, with JSON, Markdown and CSV forms.

Each record holds the test name, the profile, the plant index, the time of the scored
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
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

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
from .params import AeroParams, Profile, get_profile
from .streams import episode_seed
from .suites import (
    DEFAULT_STEPS_DEG,
    DURATION,
    N_RANDOM_PLANTS,
    N_VALIDATION_PLANTS,
    PROTOCOL_VERSION,
    SUITES,
    VALIDATION_SEED,
    VALIDATION_VERSION,
    BenchTest,
    disturbance_tests,
    protocol_tests,
    randomized_plants,
    tracking_tests,
    validation_plants,
    validation_tests,
)
from .vector import HalfQuadYawVectorEnv

__all__ = [
    "Policy",
    "BenchTest",
    "protocol_tests",
    "run_protocol",
    "validation_tests",
    "validation_plants",
    "run_validation",
    "disturbance_tests",
    "tracking_tests",
    "run_suite",
    "SUITES",
    "randomized_plants",
    "run_episode",
    "Scorecard",
    "RunSettings",
    "PROTOCOL_VERSION",
    "VALIDATION_VERSION",
]

#: an episode's setpoint stretch shorter than this is not scored, s (the peak-time spec)
MIN_SCORED_S = 2.0


class Policy(Protocol):
    """Anything with SB3's ``predict``: classical baselines and trained agents alike."""

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]: ...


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
        heading = f"### {self.policy} on `{self.profile}`" + (f": the {suite} suite" if suite else "")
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
            name = r["test"] + (f" #{r['plant']}" if r.get("plant") is not None else "")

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
            return (f"{r['peak_time_s']:.2f}{mark('t_p')} | {r['peak_time_ratio']:.2f} | {po} | "
                    f"{r['steady_state_error_deg']:.2f}{mark('e_ss')}")  # fmt: skip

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
        w.writerow(["test", "plant", "t", "reference", "yaw", "gyro", "voltage"])
        s = self.series
        for j, rec in enumerate(self.records):
            for k in range(s["t"].size):
                w.writerow(
                    [
                        rec["test"],
                        "" if rec.get("plant") is None else rec["plant"],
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


@dataclass(frozen=True)
class _Batch:
    """What one batched pass runs: each row a test on plant ``plants[i or 0]``, at the period ``dt``."""

    profile: str
    nominal: AeroParams
    plants: list[AeroParams]
    rows: list[tuple[BenchTest, int | None]]
    dt: float

    @classmethod
    def on(cls, profile: str | Profile, params: AeroParams | None, tests: list[BenchTest], dt: float,
           n_plants: int = N_RANDOM_PLANTS) -> _Batch:  # fmt: skip
        """``tests`` on a profile's plants: its one plant, or its seeded set when it is randomised."""
        prof = get_profile(profile)
        nominal = params if params is not None else prof.nominal
        plants = randomized_plants(prof.with_nominal(nominal), n_plants) if prof.randomized else [nominal]
        rows = [(t, i if prof.randomized else None) for i, _ in enumerate(plants) for t in tests]
        return cls(prof.name, nominal, plants, rows, dt)


def run_protocol(
    policy: Policy,
    profile: str | Profile = "lab",
    dt: float = 0.02,
    params: AeroParams | None = None,
    steps_deg: Sequence[float] = DEFAULT_STEPS_DEG,
    start_yaws_deg: Sequence[float] = (0.0,),
    n_plants: int = N_RANDOM_PLANTS,
    seed: int = 0,
    name: str = "policy",
    record: bool = True,
    deterministic: bool = True,
    env: gym.Env | None = None,
    plant: int | None = None,
) -> Scorecard:
    """Run ``policy`` through the protocol: ``run_suite(policy, "lab", ...)``.

    Arguments as :func:`run_suite`'s, with the profile second.
    """
    return run_suite(policy, "lab", profile, dt, params, n_plants, seed, name, record, deterministic,
                     steps_deg=steps_deg, start_yaws_deg=start_yaws_deg, env=env, plant=plant)  # fmt: skip


def run_validation(
    policy: Policy,
    profile: str | Profile = "lab",
    dt: float = 0.02,
    params: AeroParams | None = None,
    seed: int = VALIDATION_SEED,
    name: str = "policy",
    record: bool = False,
    deterministic: bool = True,
    n_plants: int = N_VALIDATION_PLANTS,
) -> Scorecard:
    """Run ``policy`` through the validation suite (see the module doc) on a profile's plants.

    Training ranks checkpoints on this (``halfquad train``'s ``best_model.zip``), so that
    the protocol's scorecard of the model it hands back is a score on unseen cases.
    Arguments as :func:`run_protocol`'s; plant 0 is the nominal, and ``n_plants`` more are
    drawn (:func:`~halfquad_gym.suites.validation_plants`; 3 by default).
    """
    prof = get_profile(profile)
    nominal = params if params is not None else prof.nominal
    plants = validation_plants(prof, nominal, n_plants)
    rows: list[tuple[BenchTest, int | None]] = [(t, i) for i, _ in enumerate(plants) for t in validation_tests()]
    return _run_batch(
        policy, _Batch(prof.name, nominal, plants, rows, dt), RunSettings(name, seed, record, deterministic)
    )


def run_suite(
    policy: Policy,
    suite: str = "lab",
    profile: str | Profile = "lab",
    dt: float = 0.02,
    params: AeroParams | None = None,
    n_plants: int = N_RANDOM_PLANTS,
    seed: int = 0,
    name: str = "policy",
    record: bool = True,
    deterministic: bool = True,
    *,
    steps_deg: Sequence[float] = DEFAULT_STEPS_DEG,
    start_yaws_deg: Sequence[float] = (0.0,),
    env: gym.Env | None = None,
    plant: int | None = None,
) -> Scorecard:
    """Run ``policy`` through one suite of :data:`SUITES` on a profile's plants, or through one environment.

    ``"lab"`` is the protocol (:func:`~halfquad_gym.suites.protocol_tests`);
    ``"disturbance"`` holds a setpoint through each disturbance kind
    (:func:`disturbance_tests`); ``"tracking"`` follows sines and a ramp
    (:func:`tracking_tests`).  A randomised profile runs each test on its seeded plants.

    Parameters
    ----------
    policy : Policy
        Anything with SB3's ``predict``.  It gets a batch of observations, one row
        per test (and plant), and ``episode_start`` on the first step.
    suite : str
        One of :data:`SUITES`.
    profile : str or Profile
        A profile name (:data:`~halfquad_gym.params.PROFILES`) or a Profile (ignored with ``env``).
    dt : float
        Control period, s (with ``env``, the env's own).
    params : AeroParams, optional
        Nominal plant replacing the profile's values.
    n_plants : int
        Number of seeded plants on a randomised profile.
    seed : int
        The run's seed, from which each episode's streams are keyed
        (:func:`~halfquad_gym.streams.episode_seed`).
    name : str
        Policy name for the scorecard.
    record : bool
        Keep the time series (for CSV and plots).
    deterministic : bool
        Passed to ``predict``.
    steps_deg : sequence of float
        ``"lab"`` only: the step sizes of the step tests, deg.
    start_yaws_deg : sequence of float
        ``"lab"`` only: the yaws the step tests start from, deg (the protocol's: 0).
    env : gymnasium.Env, optional
        A single ``HalfQuadYaw`` environment on any plant: the tests run through it one
        by one (a batch of one row each), instead of the batched simulator.  Its
        episodes must last the suites' 20 s.
    plant : int, optional
        With ``env``: the index of the env's plant among a randomised profile's seeded
        plants (:func:`randomized_plants`), so that its episodes draw what the batched
        pass draws on that plant; ``None`` (default): a profile's one plant.

    Returns
    -------
    Scorecard
    """
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; allowed: {list(SUITES)}")
    if suite == "lab":
        tests = protocol_tests(steps_deg, start_yaws_deg)
    elif (tuple(steps_deg), tuple(start_yaws_deg)) != (tuple(DEFAULT_STEPS_DEG), (0.0,)):
        raise ValueError(f"steps_deg and start_yaws_deg shape the lab suite's steps; the {suite} suite has none")
    else:
        tests = disturbance_tests() if suite == "disturbance" else tracking_tests()
    run = RunSettings(name, seed, record, deterministic)
    if env is not None:
        return _run_single_env(policy, env, tests, run, plant)
    if plant is not None:
        raise ValueError("plant= names the plant of env=; without env the suite runs every plant")
    return _run_batch(policy, _Batch.on(profile, params, tests, dt, n_plants), run)


def _run_batch(policy: Policy, batch: _Batch, run: RunSettings) -> Scorecard:
    """Every row of ``batch`` at once through the vector environment, then scored."""
    rows, n = batch.rows, len(batch.rows)
    venv = HalfQuadYawVectorEnv(n, profile=Profile(batch.profile, batch.nominal), dt=batch.dt, episode_seconds=DURATION)
    options: dict[str, Any] = {
        "reference": [t.reference for t, _ in rows],
        "initial_yaw": np.array([t.initial_yaw for t, _ in rows]),
        "params": [batch.plants[i or 0] for _, i in rows],
    }
    if any(t.disturbance is not None for t, _ in rows):
        options["disturbance"] = [None if t.disturbance is None else list(t.disturbance) for t, _ in rows]
    obs, info = venv.reset(seed=[episode_seed(run.seed, t.name, _plant_key(i)) for t, i in rows], options=options)
    series = _Series(n, venv.n_steps)
    series.record(0, info, obs)
    state = None
    start = np.ones(n, dtype=bool)
    for k in range(venv.n_steps):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=run.deterministic)
        start = np.zeros(n, dtype=bool)
        obs, _, _, _, info = venv.step(np.asarray(action, dtype=np.float64).reshape(n, 1))
        series.record(k + 1, info, obs)
    per_row = [batch.plants[i or 0] for _, i in rows]
    return _scorecard(run, batch.profile, venv.dt, rows, series, batch.nominal.voltage_limit, per_row)


def _plant_key(index: int | None) -> int:
    """The plant's part of an episode's key: 0 for a profile's one plant, ``1 + i`` for plant ``i`` of a set."""
    return 0 if index is None else 1 + index


def _play(
    policy: Policy, env: gym.Env, seed: int, options: dict[str, Any] | None, deterministic: bool
) -> Iterator[tuple[np.ndarray, dict[str, Any], bool]]:
    """One episode of ``policy`` on a single env: ``(obs, info, done)`` after the reset and after every step."""
    obs, info = env.reset(seed=seed, options=options)
    yield obs, info, False
    state = None
    start = np.ones(1, dtype=bool)
    while True:
        action, state = policy.predict(obs[None, :], state=state, episode_start=start, deterministic=deterministic)
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float64).reshape(1))
        done = bool(terminated or truncated)
        yield obs, info, done
        if done:
            return


def _run_single_env(
    policy: Policy, env: gym.Env, tests: list[BenchTest], run: RunSettings, plant_index: int | None = None
) -> Scorecard:
    """A suite's ``tests`` through one single environment, test by test (see :func:`run_suite`)."""
    base: Any = env.unwrapped
    dt = float(base.dt)
    steps = int(round(DURATION / dt))
    series = _Series(len(tests), steps)
    for j, test in enumerate(tests):
        options = {"reference": test.reference, "initial_yaw": test.initial_yaw}
        if test.disturbance is not None:
            options["disturbance"] = list(test.disturbance)
        episode = episode_seed(run.seed, test.name, _plant_key(plant_index))
        for k, (obs, info, done) in enumerate(_play(policy, env, episode, options, run.deterministic)):
            series.record(k, info, obs, j)
            if k == steps:
                break
            if done:
                raise ValueError(
                    f"the environment's episode ended after {k * dt:g} s; every suite needs {DURATION:g} s "
                    f"(make it with episode_seconds={DURATION:g} and max_episode_steps={steps})"
                )
    profile = getattr(base, "profile", "custom")
    rows = [(t, plant_index) for t in tests]
    plant = base.plant.params
    return _scorecard(run, profile, dt, rows, series, float(plant.voltage_limit), [plant] * len(rows))


def run_episode(
    policy: Policy,
    env: gym.Env,
    seed: int = 0,
    name: str = "policy",
    options: dict[str, Any] | None = None,
    deterministic: bool = True,
    on_step: Any = None,
) -> Scorecard:
    """One episode of ``policy`` on ``env`` (simulated or real), every setpoint change scored.

    The same :func:`~halfquad_gym.metrics.step_metrics` and pass verdicts as the
    protocol: each constant stretch of the reference is one step, from the previous
    level (the episode's starting yaw for the first) to this one, scored from its start
    to the next change (that sample included) or the episode's end; stretches shorter
    than :data:`MIN_SCORED_S` are not scored.  On a 20 s ``lab_square`` episode that is
    the protocol's ``lab_square`` test (the +90 deg step at 10 s).  Records are named
    ``step@<time>s``.

    Parameters
    ----------
    policy : Policy
        Anything with SB3's ``predict``.
    env : gymnasium.Env
        A ``HalfQuadYaw`` environment, on any plant.
    seed : int
        Seed of the reset.
    name : str
        Policy name for the scorecard.
    options : dict, optional
        Reset options (``initial_yaw``, ``reference``).
    deterministic : bool
        Passed to ``predict``.
    on_step : callable, optional
        Called with ``(k, obs, info)`` after the reset (``k = 0``) and after every step
        (progress reports, recording as it goes).

    Returns
    -------
    Scorecard
        One record per scored step; its series hold the whole episode once per record.
    """
    base: Any = env.unwrapped
    dt = float(base.dt)
    t: list[float] = []
    yaw: list[float] = []
    ref: list[float] = []
    gyro: list[float] = []
    volt: list[float] = []
    for k, (obs, info, _) in enumerate(_play(policy, env, seed, options, deterministic)):
        t.append(k * dt)
        yaw.append(info["yaw"])
        ref.append(info["reference"])
        gyro.append(float(obs[1]))
        if k > 0:
            volt.append(info["voltage"])  # held over the period before this sample
        if on_step is not None:
            on_step(k, obs, info)
    volt.append(volt[-1] if volt else 0.0)
    r = np.array(ref)
    changes = [0, *(np.flatnonzero(np.abs(np.diff(r)) > 1e-12) + 1).tolist()]
    tests = []
    ends = [*changes[1:], len(t)]
    for i, (k, k_end) in enumerate(zip(changes, ends, strict=True)):
        r0 = float(base.schedule.initial_yaw) if i == 0 else float(r[k - 1])
        if abs(float(r[k]) - r0) <= 1e-9 or (k_end - k) * dt < MIN_SCORED_S - 1e-9:
            continue  # no step (lab_square's first half, at its starting level), or too short to score
        name_k = f"step@{k * dt:g}s"
        tests.append(BenchTest(name_k, None, r0, k * dt, r0, float(r[k]), end_time=k_end * dt))
    steps = len(t) - 1
    series = _Series(max(len(tests), 1), steps)
    series.yaw[:], series.ref[:], series.gyro[:], series.volt[:] = yaw, r, gyro, volt
    vmax = float(base.plant.params.voltage_limit)
    rows = [(x, None) for x in tests]
    return _scorecard(RunSettings(name, seed, True, deterministic), getattr(base, "profile", "custom"), dt, rows,
                      series, vmax, [base.plant.params] * len(rows))  # fmt: skip


class _Series:
    """The recorded time series of a protocol run, one row per test."""

    def __init__(self, n: int, steps: int) -> None:
        self.yaw = np.empty((n, steps + 1))
        self.ref = np.empty((n, steps + 1))
        self.gyro = np.empty((n, steps + 1))
        self.volt = np.zeros((n, steps + 1))
        self.steps = steps

    def record(self, k: int, info: dict[str, Any], obs: np.ndarray, row: Any = slice(None)) -> None:
        """Sample ``k`` of ``row`` (all rows by default); the voltage of step k is held from t_(k-1)."""
        self.yaw[row, k], self.ref[row, k] = info["yaw"], info["reference"]
        self.gyro[row, k] = np.asarray(obs)[..., 1]
        if k > 0:
            self.volt[row, k - 1] = info["voltage"]
        if k == self.steps:
            self.volt[row, k] = self.volt[row, k - 1]


@functools.lru_cache(maxsize=4096)
def _limit(plant: AeroParams, distance: float) -> float:
    """The time-optimal limit of a step (cached: the randomised protocol asks for the same ones again)."""
    return time_optimal(plant, distance)


#: the step metrics a tracking record leaves at NaN (it has no single step)
_STEP_ONLY = tuple(f.name for f in fields(StepMetrics) if f.name not in {g.name for g in fields(TrackingMetrics)})


def _scorecard(
    run: RunSettings,
    profile: str,
    dt: float,
    rows: Sequence[tuple[BenchTest, int | None]],
    series: _Series,
    vmax: float,
    plants: Sequence[AeroParams],
) -> Scorecard:
    """Score every row's recorded response with :func:`~halfquad_gym.metrics.step_metrics`, and its
    peak time against the time-optimal limit of its plant (``plants``, one per row)."""
    t = np.arange(series.steps + 1) * dt
    records = []
    for j, (test, plant) in enumerate(rows):
        m = (t >= test.step_time - 1e-9) & (t <= test.end_time + 1e-9)
        rec: dict[str, Any] = {"test": test.name, "profile": profile, "plant": plant, "step_time_s": test.step_time,
                               "setpoint_deg": math.degrees(test.r1)}  # fmt: skip
        if test.kind == "track":
            rec["setpoint_deg"] = math.nan  # a moving setpoint
            rec.update({k: math.nan for k in _STEP_ONLY})
            rec.update(tracking_metrics(t[m], series.yaw[j, m], series.ref[j, m], u=series.volt[j, m],
                                        voltage_limit=vmax).as_dict())  # fmt: skip
        elif test.kind == "reject":
            rec.update({k: math.nan for k in _STEP_ONLY})
            rec.update(rejection_metrics(t[m], series.yaw[j, m], test.r1, series.volt[j, m],
                                         recover_from=test.recover_from,
                                         deviation_bound_deg=test.deviation_bound_deg,
                                         voltage_limit=vmax).as_dict())  # fmt: skip
        else:
            rec.update(step_metrics(t[m] - test.step_time, series.yaw[j, m], test.r0, test.r1, u=series.volt[j, m],
                                    voltage_limit=vmax).as_dict())  # fmt: skip
        limit = _limit(plants[j], test.r1 - test.r0) if test.kind == "step" else math.nan
        rec["time_optimal_s"] = limit
        rec["peak_time_ratio"] = rec["peak_time_s"] / limit if limit > 0 else math.nan
        records.append(rec)
    data = {"t": t, "yaw": series.yaw, "reference": series.ref, "gyro": series.gyro, "voltage": series.volt}
    return Scorecard(run.name, profile, dt, records, data if run.record else {}, vmax)
