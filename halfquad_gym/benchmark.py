"""The fixed benchmark protocol: every policy with ``predict`` is scored the same way.

Protocol (version 1):

* ``lab_square``: the lab guide's test.  The reference is the +/-45 deg square wave
  with a 10 s half period, the plant starts at rest at -45 deg, and the +90 deg step
  at t = 10 s is scored over 10 s <= t < 20 s.
* ``step_+10`` ... ``step_-90``: steps from rest at 0 deg to +/-10, +/-45 and +/-90 deg
  at t = 0, scored over 20 s.  (+/-180 deg steps are available with ``steps_deg``
  but are not in the default set: no controller can reach a 180 deg peak within the
  2 s spec while staying at the 24 V limit for at most 0.5 s; see the README.)
* Every test runs for 20 s at the policy's control period (50 Hz by default) through
  the vector environment, so a whole profile is one batched pass over the physics.
* ``ideal`` and ``lab`` run each test once; ``randomized`` runs each on the same 20
  seeded plants (``sample_params`` with seed 2024 + plant index).  Sensor noise is
  seeded too (``seed``), so scorecards are reproducible.

Each record holds the test name, the profile, the plant index, the metrics of
:func:`halfquad_gym.metrics.step_metrics` (``peak_time_s``, ``overshoot_pct``,
``steady_state_error_deg``, ``rise_time_s``, ``settling_time_s``,
``saturated_time_s``, ``iae``, ``max_abs_voltage``) and ``passed``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .fileio import atomic_write_text
from .metrics import LAB_SPECS, step_metrics
from .params import AeroParams, get_profile, sample_params
from .references import DEG, LabSquare, Step
from .vector import HalfQuadYawVectorEnv

__all__ = ["Policy", "BenchTest", "protocol_tests", "run_protocol", "Scorecard", "PROTOCOL_VERSION"]

PROTOCOL_VERSION = 1
DURATION = 20.0  # s
DEFAULT_STEPS_DEG = (10.0, 45.0, 90.0)
N_RANDOM_PLANTS = 20
PLANT_SEED = 2024


class Policy(Protocol):
    """Anything with SB3's ``predict``: classical baselines and trained agents alike."""

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True): ...


@dataclass(frozen=True)
class BenchTest:
    """One test of the protocol: a reference, where it starts, and the scored window."""

    name: str
    reference: Any
    initial_yaw: float
    step_time: float
    r0: float
    r1: float


def protocol_tests(steps_deg=DEFAULT_STEPS_DEG) -> list[BenchTest]:
    """The protocol's tests: ``lab_square`` and steps of +/- each of ``steps_deg`` from rest."""
    a = 45 * DEG
    tests = [BenchTest("lab_square", LabSquare(amplitude=a, half_period=10.0), -a, 10.0, -a, a)]
    for s in steps_deg:
        s = float(s)
        if not (0 < s <= 360):
            raise ValueError(f"step sizes must be in (0, 360] deg, got {s}")
        for sign in (1, -1):
            tests.append(BenchTest(f"step_{sign * s:+g}", Step(final=sign * s * DEG), 0.0, 0.0, 0.0, sign * s * DEG))
    return tests


def randomized_plants(nominal: AeroParams, n: int = N_RANDOM_PLANTS) -> list[AeroParams]:
    """The fixed, seeded set of randomized plants of the protocol."""
    return [sample_params(nominal, np.random.default_rng(PLANT_SEED + i)) for i in range(n)]


@dataclass
class Scorecard:
    """Records of one protocol run, with the time series when recorded."""

    policy: str
    profile: str
    dt: float
    records: list[dict[str, Any]]
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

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
            "mean_iae": float(np.mean([r["iae"] for r in self.records])),
        }

    def to_json(self) -> str:
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        data = {
            "protocol_version": PROTOCOL_VERSION,
            "policy": self.policy,
            "profile": self.profile,
            "dt": self.dt,
            "specs": LAB_SPECS.__dict__,
            "summary": self.summary(),
            "records": [{k: clean(v) for k, v in r.items()} for r in self.records],
        }
        return json.dumps(data, indent=2)

    def save_json(self, path) -> None:
        """Write the scorecard as JSON, atomically."""
        atomic_write_text(path, self.to_json())

    def to_markdown(self, title: bool = True) -> str:
        """A table, one row per test, with each spec's pass or fail."""
        lines = [f"### {self.policy} on `{self.profile}`", ""] if title else []
        lines += [
            "| test | t_p (s) | PO (%) | e_ss (deg) | t_sat (s) | max V | IAE | pass |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in self.records:
            name = r["test"] + (f" #{r['plant']}" if r.get("plant") is not None else "")
            mark = {True: "", False: " ✗"}
            lines.append(
                f"| {name} | {r['peak_time_s']:.2f}{mark[r['pass_t_p']]} | {r['overshoot_pct']:.1f}{mark[r['pass_PO']]}"
                f" | {r['steady_state_error_deg']:.2f}{mark[r['pass_e_ss']]}"
                f" | {r['saturated_time_s']:.2f}{mark[r['pass_voltage']]} | {r['max_abs_voltage']:.1f}"
                f" | {r['iae']:.3f} | {'pass' if r['passed'] else 'FAIL'} |"
            )
        s = self.summary()
        lines += ["", f"{s['passed']}/{s['tests']} tests pass every spec; mean IAE {s['mean_iae']:.3f} rad s."]
        return "\n".join(lines)

    def save_markdown(self, path) -> None:
        atomic_write_text(path, self.to_markdown() + "\n")

    def save_csv(self, path) -> None:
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


def run_protocol(
    policy: Policy,
    profile: str = "lab",
    dt: float = 0.02,
    params: AeroParams | None = None,
    steps_deg=DEFAULT_STEPS_DEG,
    n_plants: int = N_RANDOM_PLANTS,
    seed: int = 0,
    name: str = "policy",
    record: bool = True,
    deterministic: bool = True,
) -> Scorecard:
    """Run ``policy`` through the protocol on one profile.

    Parameters
    ----------
    policy : Policy
        Anything with SB3's ``predict``.  It gets a batch of observations, one row
        per test (and plant), and ``episode_start`` on the first step.
    profile : str
        ``"ideal"``, ``"lab"`` or ``"randomized"``.
    dt : float
        Control period, s.
    params : AeroParams, optional
        Nominal plant replacing the profile's values.
    steps_deg : sequence of float
        Step sizes of the step tests, deg.
    n_plants : int
        Number of seeded plants on ``randomized``.
    seed : int
        Seed of the sensor noise and gyro bias.
    name : str
        Policy name for the scorecard.
    record : bool
        Keep the time series (for CSV and plots).

    Returns
    -------
    Scorecard
    """
    nominal = params if params is not None else get_profile(profile)
    tests = protocol_tests(steps_deg)
    plants = randomized_plants(nominal, n_plants) if profile == "randomized" else [nominal]
    rows = [(t, i) for i, _ in enumerate(plants) for t in tests]
    n = len(rows)
    env = HalfQuadYawVectorEnv(n, profile="lab" if profile == "randomized" else profile, params=nominal, dt=dt,
                               episode_seconds=DURATION)  # fmt: skip
    obs, info = env.reset(
        seed=seed,
        options={
            "reference": [t.reference for t, _ in rows],
            "initial_yaw": np.array([t.initial_yaw for t, _ in rows]),
            "params": [plants[i] for _, i in rows],
        },
    )
    steps = env.n_steps
    yaw = np.empty((n, steps + 1))
    ref = np.empty((n, steps + 1))
    gyro = np.empty((n, steps + 1))
    volt = np.zeros((n, steps + 1))
    yaw[:, 0], ref[:, 0], gyro[:, 0] = info["yaw"], info["reference"], obs[:, 1]
    state = None
    start = np.ones(n, dtype=bool)
    for k in range(steps):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        start = np.zeros(n, dtype=bool)
        obs, _, _, _, info = env.step(np.asarray(action, dtype=np.float64).reshape(n, 1))
        yaw[:, k + 1], ref[:, k + 1], gyro[:, k + 1] = info["yaw"], info["reference"], obs[:, 1]
        volt[:, k] = info["voltage"]  # held over [t_k, t_k+1)
    volt[:, steps] = volt[:, steps - 1]
    t = np.arange(steps + 1) * dt
    records = []
    vmax = nominal.voltage_limit
    for j, (test, i) in enumerate(rows):
        m = t >= test.step_time - 1e-9
        sm = step_metrics(t[m] - test.step_time, yaw[j, m], test.r0, test.r1, u=volt[j, m], voltage_limit=vmax)
        rec = {"test": test.name, "profile": profile, "plant": i if profile == "randomized" else None}
        rec.update(sm.as_dict())
        records.append(rec)
    series = {"t": t, "yaw": yaw, "reference": ref, "gyro": gyro, "voltage": volt} if record else {}
    return Scorecard(name, profile, dt, records, series)
