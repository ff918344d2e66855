"""Scoring: run any policy with ``predict`` through a suite, and its scorecard.

The suites themselves (the protocol's tests, the validation suite, the disturbance and
tracking suites, their plants and seeds) are :mod:`halfquad_gym.suites`, re-exported
here.  :func:`run_protocol`, :func:`run_validation` and :func:`run_suite` run every test
of a suite at once through the vector environment (or one by one through a single env);
:class:`Scorecard` (:mod:`halfquad_gym.scorecard`, re-exported here) holds the records,
with JSON, Markdown and CSV forms; it says what each record holds.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from .deprecation import renamed, renamed_attributes
from .params import AeroParams, Profile, get_profile
from .scorecard import MIN_SCORED_S, RunSettings, Scorecard, Series, score_recording, score_series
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
    randomized_params,
    tracking_tests,
    validation_params,
    validation_tests,
)
from .vector import HalfQuadYawVectorEnv

__all__ = [
    "Policy",
    "BenchTest",
    "protocol_tests",
    "run_protocol",
    "validation_tests",
    "validation_params",
    "run_validation",
    "run_protocol_and_validation",
    "disturbance_tests",
    "tracking_tests",
    "run_suite",
    "SUITES",
    "randomized_params",
    "run_episode",
    "score_recording",
    "MIN_SCORED_S",
    "Scorecard",
    "RunSettings",
    "PROTOCOL_VERSION",
    "VALIDATION_VERSION",
]


class Policy(Protocol):
    """Anything with SB3's ``predict``: classical baselines and trained agents alike."""

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]: ...


@dataclass(frozen=True)
class _Batch:
    """What one batched pass runs: each row a test on the plant ``params[i or 0]`` (the index is the row's draw), at
    the period ``dt``."""

    profile: str
    nominal: AeroParams
    params: list[AeroParams]
    rows: list[tuple[BenchTest, int | None]]
    dt: float

    @classmethod
    def on(
        cls,
        profile: str | Profile,
        params: AeroParams | None,
        tests: list[BenchTest],
        dt: float,
        n_plants: int = N_RANDOM_PLANTS,
    ) -> _Batch:
        """``tests`` on a profile's plants: its one plant, or its seeded set when it is randomised."""
        prof = get_profile(profile)
        nominal = params if params is not None else prof.nominal
        drawn = randomized_params(prof.with_nominal(nominal), n_plants) if prof.randomized else [nominal]
        rows = [(t, i if prof.randomized else None) for i, _ in enumerate(drawn) for t in tests]
        return cls(prof.name, nominal, drawn, rows, dt)

    def per_row(self) -> list[AeroParams]:  # each row's plant
        return [self.params[i or 0] for _, i in self.rows]

    @classmethod
    def validation(cls, profile: str | Profile, params: AeroParams | None, dt: float, n_plants: int) -> _Batch:
        """The validation suite on a profile's nominal (``params`` where given) and ``n_plants`` drawn plants."""
        prof = get_profile(profile)
        nominal, tests = params if params is not None else prof.nominal, validation_tests()
        drawn = validation_params(prof, nominal, n_plants)
        return cls(prof.name, nominal, drawn, [(t, i) for i, _ in enumerate(drawn) for t in tests], dt)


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
    *,
    draw: int | None = None,
) -> Scorecard:
    """Run ``policy`` through the protocol: ``run_suite(policy, "protocol", ...)``.

    Arguments as :func:`run_suite`'s, with the profile second (``plant``: ``draw``'s name in 0.4).
    """
    if plant is not None:
        draw = renamed("run_protocol(plant=)", "draw=", plant)
    return run_suite(
        policy,
        "protocol",
        profile,
        dt,
        params,
        n_plants,
        seed,
        name,
        record,
        deterministic,
        steps_deg=steps_deg,
        start_yaws_deg=start_yaws_deg,
        env=env,
        draw=draw,
    )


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
    drawn (:func:`~halfquad_gym.suites.validation_params`; 3 by default).
    """
    run = RunSettings(name, seed, record, deterministic)
    return _run_batches(policy, [_Batch.validation(profile, params, dt, n_plants)], [run])[0]


def run_protocol_and_validation(
    policy: Policy,
    profile: str | Profile = "lab",
    dt: float = 0.02,
    n_plants: int = N_VALIDATION_PLANTS,
    deterministic: bool = True,
) -> tuple[Scorecard, Scorecard]:
    """``run_protocol(policy, profile, dt, record=False)`` and ``run_validation(policy, profile, dt, n_plants=
    n_plants)`` in one vector env of both suites' rows (training's evaluation), the policy acting on each suite's
    rows apart: every record is its suite's own to a few ulp, for a deterministic policy that keeps its memory
    in ``state`` (not on itself by row index, as MPC's warm starts)."""
    runs = [RunSettings("policy", seed, False, deterministic) for seed in (0, VALIDATION_SEED)]
    batches = [_Batch.on(profile, None, protocol_tests(), dt), _Batch.validation(profile, None, dt, n_plants)]
    protocol, validation = _run_batches(policy, batches, runs)
    return protocol, validation


def run_suite(
    policy: Policy,
    suite: str = "protocol",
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
    draw: int | None = None,
    plant: int | None = None,
) -> Scorecard:
    """Run ``policy`` through one suite of :data:`SUITES` on a profile's plants, or through one environment.

    ``"protocol"`` is the protocol (:func:`~halfquad_gym.suites.protocol_tests`);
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
        ``"protocol"`` only: the step sizes of the step tests, deg.
    start_yaws_deg : sequence of float
        ``"protocol"`` only: the yaws the step tests start from, deg (the protocol's: 0).
    env : gymnasium.Env, optional
        A single ``HalfQuadYaw`` environment on any plant: the tests run through it one
        by one (a batch of one row each), instead of the batched simulator.  Its
        episodes must last the suites' 20 s.
    draw : int, optional
        With ``env``: the index of the env's plant among a randomised profile's seeded
        draws (:func:`randomized_params`), so that its episodes draw what the batched
        pass draws on that plant; ``None`` (default): a profile's one plant.  The
        records' ``draw`` field holds it.
    plant : int, optional
        ``draw``'s name in 0.4, for one release.

    Returns
    -------
    Scorecard
    """
    if plant is not None:
        draw = renamed("run_suite(plant=)", "draw=", plant)
    if suite == "lab":
        suite = renamed('run_suite(suite="lab")', 'suite="protocol"', "protocol")
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; allowed: {list(SUITES)}")
    if suite == "protocol":
        tests = protocol_tests(steps_deg, start_yaws_deg)
    elif (tuple(steps_deg), tuple(start_yaws_deg)) != (tuple(DEFAULT_STEPS_DEG), (0.0,)):
        raise ValueError(f"steps_deg and start_yaws_deg shape the protocol's steps; the {suite} suite has none")
    else:
        tests = disturbance_tests() if suite == "disturbance" else tracking_tests()
    run = RunSettings(name, seed, record, deterministic)
    if env is not None:
        return _run_single_env(policy, env, tests, run, draw)
    if draw is not None:
        raise ValueError("draw= names the draw of env='s plant; without env the suite runs every draw")
    return _run_batches(policy, [_Batch.on(profile, params, tests, dt, n_plants)], [run])[0]


def _run_batches(policy: Policy, batches: list[_Batch], runs: list[RunSettings]) -> list[Scorecard]:
    """Every row of ``batches`` (one profile, nominal plant and period) at once through one vector env, each batch
    acted on (``predict`` on its rows: torch rounds by batch size) and scored apart, with its ``runs``' settings."""
    first = batches[0]
    rows = [(t, i, run) for b, run in zip(batches, runs, strict=True) for t, i in b.rows]
    n = len(rows)
    venv = HalfQuadYawVectorEnv(n, profile=Profile(first.profile, first.nominal), dt=first.dt, episode_seconds=DURATION)
    options: dict[str, Any] = {
        "schedule": [t.schedule for t, *_ in rows],
        "initial_yaw": np.array([t.initial_yaw for t, *_ in rows]),
        "params": [p for b in batches for p in b.per_row()],
    }
    if any(t.disturbance is not None for t, *_ in rows):
        options["disturbance"] = [None if t.disturbance is None else list(t.disturbance) for t, *_ in rows]
    seeds: list[int | None] = [episode_seed(run.seed, t.name, _draw_key(i)) for t, i, run in rows]
    obs, info = venv.reset(seed=seeds, options=options)
    series = Series(n, venv.n_steps)
    series.record(0, info, obs)
    parts = [slice(a, b) for a, b in itertools.pairwise([0, *itertools.accumulate(len(b.rows) for b in batches)])]
    states: list[Any] = [None] * len(batches)
    start, action = np.ones(n, dtype=bool), np.empty((n, 1))
    for k in range(venv.n_steps):
        for j, (rows_j, run) in enumerate(zip(parts, runs, strict=True)):
            act, states[j] = policy.predict(
                obs[rows_j], state=states[j], episode_start=start[rows_j], deterministic=run.deterministic
            )
            action[rows_j] = np.asarray(act, dtype=np.float64).reshape(rows_j.stop - rows_j.start, 1)
        start = np.zeros(n, dtype=bool)
        obs, _, _, _, info = venv.step(action)
        series.record(k + 1, info, obs)
    return [
        score_series(run, b.profile, venv.dt, b.rows, series.take(j), b.nominal.voltage_limit, b.per_row())
        for b, run, j in zip(batches, runs, parts, strict=True)
    ]


def _draw_key(index: int | None) -> int:
    """The draw's part of an episode's key: 0 for a profile's one plant, ``1 + i`` for plant ``i`` of a set."""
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
    policy: Policy, env: gym.Env, tests: list[BenchTest], run: RunSettings, draw: int | None = None
) -> Scorecard:
    """A suite's ``tests`` through one single environment, test by test (see :func:`run_suite`)."""
    base: Any = env.unwrapped
    dt = float(base.dt)
    steps = int(round(DURATION / dt))
    series = Series(len(tests), steps)
    for j, test in enumerate(tests):
        options = {"schedule": test.schedule, "initial_yaw": test.initial_yaw}
        if test.disturbance is not None:
            options["disturbance"] = list(test.disturbance)
        episode = episode_seed(run.seed, test.name, _draw_key(draw))
        for k, (obs, info, done) in enumerate(_play(policy, env, episode, options, run.deterministic)):
            series.record(k, info, obs, j)
            if k == steps:
                break
            if done:
                raise ValueError(
                    f"the environment's episode ended after {k * dt:g} s; every suite needs {DURATION:g} s "
                    f"(make it with episode_seconds={DURATION:g} and max_episode_steps={steps})"
                )
    profile = getattr(base, "scored_on", "custom")
    rows = [(t, draw) for t in tests]
    plant = base.plant.params
    return score_series(run, profile, dt, rows, series, float(plant.voltage_limit), [plant] * len(rows))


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
    return score_recording(
        RunSettings(name, seed, True, deterministic),
        getattr(base, "scored_on", "custom"),
        dt,
        ref,
        yaw,
        volt,
        float(base.schedule.initial_yaw),
        base.plant.params,
        gyro,
    )


#: the names of 0.4 (a plant's parameters were "plants"), for one release
__getattr__ = renamed_attributes(
    __name__,
    {
        "randomized_plants": "halfquad_gym.suites.randomized_params",
        "validation_plants": "halfquad_gym.suites.validation_params",
    },
)
