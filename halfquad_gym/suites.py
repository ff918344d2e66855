"""The benchmark's suites: which tests a policy is scored on, on which plants, with which seeds.

Protocol (version 2):

* ``lab_square``: the lab guide's test.  The reference is the +/-45 deg square wave
  with a 10 s half period, the plant starts at rest at -45 deg, and the +90 deg step
  at t = 10 s is scored over 10 s <= t < 20 s.
* ``step_+10`` ... ``step_-90``: steps from rest at 0 deg to +/-10, +/-45 and +/-90 deg
  at t = 0, scored over 20 s.  (Larger steps are available with ``steps_deg``; the
  default set is the lab's.)
* Every test runs for 20 s at the policy's control period (50 Hz by default) through
  the vector environment, so a whole profile is one batched pass over the physics.
  With ``env=`` the tests run one after another through that single environment
  instead, whatever plant it steps (a simulator, or a real Aero); on the same plant
  the two paths agree to a few ulp.
* ``ideal`` and ``lab`` run each test once; ``randomized`` runs each on the same 20
  seeded plants (``sample_params`` with seed 2024 + plant index).
* Every episode draws its sensor noise, gyro bias and disturbances from streams of its
  own, keyed by the run's ``seed``, the test's name and the plant's index
  (:func:`~halfquad_gym.streams.episode_seed`).  So a record is one function of
  (policy, profile, test, plant, seed): a test scores the same alone, in the protocol,
  in a larger grid, batched or through a single env.  (Version 1 drew the noise of a
  whole batch from one generator, so a test's noise depended on its row.)

Validation suite (version 2, :func:`run_validation`): what training picks checkpoints
on, sharing no case with the protocol, so the protocol's scorecard of a picked model is
a test score.  Steps of +/-5, +/-30 and +/-100 deg (below, between and above the
protocol's sizes) from rest at 30 deg and at -120 deg, and a
sine (30 deg, 0.05 Hz, one period in 20 s) scored by its rms tracking error
(:func:`~halfquad_gym.metrics.tracking_metrics`), each on the profile's nominal plant and
on 3 plants of its own seeds (7919 + index; a run may draw more, up to
:data:`MAX_VALIDATION_PLANTS`): drawn from the profile's randomisation, or from
:data:`~halfquad_gym.params.RANDOMIZATION` around a fixed profile's plant.

The runners and the scorecard are :mod:`halfquad_gym.benchmark`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .deprecation import renamed, renamed_attributes
from .disturbances import (
    EncoderDrop,
    EncoderGlitch,
    GyroBiasStep,
    RandomTorque,
    TorqueImpulse,
    TorqueStep,
)
from .params import AeroParams, Profile, get_profile
from .references import LabSquare, Ramp, Sine, Step
from .units import DEG

__all__ = [
    "BenchTest",
    "protocol_tests",
    "validation_tests",
    "validation_params",
    "randomized_params",
    "disturbance_tests",
    "tracking_tests",
    "SUITES",
    "PROTOCOL_VERSION",
    "VALIDATION_VERSION",
    "N_VALIDATION_PLANTS",
    "MAX_VALIDATION_PLANTS",
    "check_validation_plants",
]

PROTOCOL_VERSION = 2
DURATION = 20.0  # s
DEFAULT_STEPS_DEG = (10.0, 45.0, 90.0)
N_RANDOM_PLANTS = 20
PLANT_SEED = 2024
VALIDATION_VERSION = 1
#: below, between and above the protocol's 10, 45 and 90 deg: 100 deg asks more saturation than any protocol step
VALIDATION_STEPS_DEG = (5.0, 30.0, 100.0)
VALIDATION_START_YAWS_DEG = (30.0, -120.0)
#: the validation sine: 30 deg at 0.05 Hz, one period in the 20 s record
VALIDATION_SINE = Sine(amplitude=30 * DEG, frequency=0.05)
N_VALIDATION_PLANTS = 3
#: the most plants a validation may draw (seeds 7919 to 8018: none is a protocol plant's 2024 + i)
MAX_VALIDATION_PLANTS = 100
VALIDATION_PLANT_SEED = 7919
#: the validation's sensor-noise seed (the protocol's default is 0)
VALIDATION_SEED = 1


@dataclass(frozen=True)
class BenchTest:
    """One test of the protocol: its schedule, where it starts, and the scored window."""

    name: str
    #: the schedule kind of the test's reference (``reference`` in 0.4)
    schedule: Any
    initial_yaw: float
    step_time: float
    r0: float
    r1: float
    #: end of the scored window, s, inclusive (the record's end by default)
    end_time: float = math.inf
    #: ``"step"`` (:func:`~halfquad_gym.metrics.step_metrics`), ``"track"``, a moving setpoint
    #: (:func:`~halfquad_gym.metrics.tracking_metrics`) or ``"reject"``, a setpoint held through a
    #: disturbance (:func:`~halfquad_gym.metrics.rejection_metrics`, scored from ``step_time``, its onset)
    kind: str = "step"
    #: the test's disturbances (:func:`~halfquad_gym.disturbances.make_disturbances`), or None
    disturbance: Any = None
    #: ``"reject"``: when the recovery is timed from, s
    recover_from: float = math.nan
    #: ``"reject"``: the largest deviation allowed, deg
    deviation_bound_deg: float = math.nan

    @property
    def reference(self) -> Any:
        """:attr:`schedule`'s name in 0.4, for one release."""
        return renamed("BenchTest.reference", "BenchTest.schedule", self.schedule)


def protocol_tests(
    steps_deg: Sequence[float] = DEFAULT_STEPS_DEG, start_yaws_deg: Sequence[float] = (0.0,)
) -> list[BenchTest]:
    """The protocol's tests: ``lab_square``, and steps of +/- each of ``steps_deg`` from rest at each start.

    Parameters
    ----------
    steps_deg : sequence of float
        Step sizes, deg, in (0, 360].
    start_yaws_deg : sequence of float
        Yaws the steps start from at rest, deg (finite).  The yaw has no end stop, so a
        step from 500 deg to 545 deg is the task of one from 0 to 45 deg.  Tests from a
        start other than 0 are named ``step_+45@500``.
    """
    a = 45 * DEG
    tests = [BenchTest("lab_square", LabSquare(amplitude=a, half_period=10.0), -a, 10.0, -a, a)]
    sizes = [float(s) for s in steps_deg]
    starts = [float(y) for y in start_yaws_deg]
    for s in sizes:
        if not (0 < s <= 360):
            raise ValueError(f"step sizes must be in (0, 360] deg, got {s:g}")
    for y in starts:
        if not math.isfinite(y):
            raise ValueError(f"start yaws must be finite angles in deg, got {y!r}")
    if not starts:
        raise ValueError("start_yaws_deg needs at least one start yaw (0 is the protocol's)")
    return _steps(tests, sizes, starts)


def _steps(tests: list[BenchTest], sizes: Sequence[float], starts: Sequence[float]) -> list[BenchTest]:
    """``tests`` plus steps of +/- each size from rest at each start (deg), named ``step_+45`` or ``step_+45@30``."""
    for y in starts:
        for s in sizes:
            for sign in (1, -1):
                y0, y1 = y * DEG, (y + sign * s) * DEG
                name = f"step_{sign * s:+g}" + ("" if y == 0.0 else f"@{y:g}")
                tests.append(BenchTest(name, Step(final=y1, initial=y0), y0, 0.0, y0, y1))
    return tests


def validation_tests() -> list[BenchTest]:
    """The validation suite's tests: steps no protocol test has, and the sine (see the module doc)."""
    tests = _steps([], VALIDATION_STEPS_DEG, VALIDATION_START_YAWS_DEG)
    sine = VALIDATION_SINE
    return [*tests, BenchTest("sine", sine, sine.offset, 0.0, sine.offset, sine.offset, kind="track")]


#: when the disturbance suite's disturbances start, s (the setpoint is held from rest before)
DISTURBANCE_ONSET = 5.0
#: how long its lasting disturbances (random torque, encoder faults) last, s
DISTURBANCE_SPAN = 10.0
#: the largest deviation the suite allows, deg: a torque may push the yaw off by up to the protocol's
#: smallest step (10 deg); a sensor fault must not move it out of the lab's 2 deg steady-state band
TORQUE_DEVIATION_DEG = 10.0
SENSOR_DEVIATION_DEG = 2.0


def disturbance_tests() -> list[BenchTest]:
    """The ``disturbance`` suite: hold 0 deg from rest, and at 5 s meet one disturbance of each kind.

    Sizes, against the lab plant's scales (full thrust 0.13 N m at 24 V, Coulomb friction
    0.011 N m, gyro zero-rate offset +/-0.5 deg/s):

    * ``torque_step``: 0.03 N m from 5 s to the end (a quarter of the motors' authority);
    * ``torque_impulse``: 0.005 N m s at 5 s (the rate jumps by 13 deg/s);
    * ``random_torque``: std 0.01 N m, 1 Hz bandwidth, for 10 s;
    * ``gyro_bias_step``: +10 deg/s at 5 s (20 times the gyro's specified offset: a stress
      test, where an observer that estimates the bias pays off);
    * ``encoder_glitch``: 5 % of the samples read 5 deg off, for 10 s;
    * ``encoder_drop``: half the samples are not refreshed for 10 s, while the yaw recovers
      from the ``torque_impulse`` knock (at rest, a dropped sample repeats the same angle).

    The recovery is timed from the onset, or from the end of a disturbance that lasts 10 s.
    """

    t0, span = DISTURBANCE_ONSET, DISTURBANCE_SPAN
    cases = [
        ("torque_step", TorqueStep(0.03, start=t0), t0, TORQUE_DEVIATION_DEG),
        ("torque_impulse", TorqueImpulse(0.005, time=t0), t0, TORQUE_DEVIATION_DEG),
        ("random_torque", RandomTorque(0.01, 1.0, start=t0, duration=span), t0 + span, TORQUE_DEVIATION_DEG),
        ("gyro_bias_step", GyroBiasStep(math.radians(10.0), start=t0), t0, SENSOR_DEVIATION_DEG),
        (
            "encoder_glitch",
            EncoderGlitch(0.05, size=math.radians(5.0), start=t0, duration=span),
            t0 + span,
            SENSOR_DEVIATION_DEG,
        ),
        (
            "encoder_drop",
            (EncoderDrop(0.5, start=t0, duration=span), TorqueImpulse(0.005, time=t0)),
            t0 + span,
            TORQUE_DEVIATION_DEG,
        ),
    ]
    hold = Step(final=0.0, initial=0.0)
    return [
        BenchTest(
            name,
            hold,
            0.0,
            t0,
            0.0,
            0.0,
            kind="reject",
            disturbance=d if isinstance(d, tuple) else (d,),
            recover_from=rec,
            deviation_bound_deg=bound,
        )
        for name, d, rec, bound in cases
    ]


#: the tracking suite's sines: 20 deg at these frequencies, Hz
TRACKING_FREQUENCIES_HZ = (0.05, 0.1, 0.2, 0.5)
TRACKING_AMPLITUDE = 20 * DEG
#: the tracking suite's ramp, rad/s
TRACKING_RAMP = 20 * DEG
#: tracking is scored from this time on, s (after the start's transient; the peak-time spec)
TRACKING_FROM = 2.0


def tracking_tests() -> list[BenchTest]:
    """The ``tracking`` suite: sines of 20 deg at 0.05, 0.1, 0.2 and 0.5 Hz and a 20 deg/s ramp, each
    from rest at its start, scored from 2 s by rms error and lag (:func:`~halfquad_gym.metrics.tracking_metrics`)."""
    tests = [
        BenchTest(
            f"sine_{f:g}Hz", Sine(amplitude=TRACKING_AMPLITUDE, frequency=f), 0.0, TRACKING_FROM, 0.0, 0.0, kind="track"
        )
        for f in TRACKING_FREQUENCIES_HZ
    ]
    ramp = Ramp(rate=TRACKING_RAMP)
    tests.append(
        BenchTest(f"ramp_{math.degrees(TRACKING_RAMP):g}dps", ramp, 0.0, TRACKING_FROM, 0.0, 0.0, kind="track")
    )
    return tests


#: the suites :func:`~halfquad_gym.benchmark.run_suite` runs: the protocol, and the two beyond the lab's specs
#: (0.4 named the protocol's suite ``"lab"``, the name of a profile; it still works for one release)
SUITES = ("protocol", "disturbance", "tracking")


def check_validation_plants(n: object) -> None:
    """Raise ``ValueError`` unless ``n`` is a number of validation plants to draw: an integer in
    [0, :data:`MAX_VALIDATION_PLANTS`]."""
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_VALIDATION_PLANTS:
        raise ValueError(f"must be an integer in [0, {MAX_VALIDATION_PLANTS}] (0: the nominal plant only), got {n!r}")


def validation_params(
    profile: str | Profile, params: AeroParams | None = None, n: int = N_VALIDATION_PLANTS
) -> list[AeroParams]:
    """The validation's plants: the nominal, then ``n`` (:data:`N_VALIDATION_PLANTS`) drawn with their own seeds.

    The draws come from the profile's own randomisation, or for a fixed plant from the
    spread it names (``aero2``: ``aero2-randomized``; others: ``randomized``) around it.
    Plant ``i`` is drawn with seed ``VALIDATION_PLANT_SEED + i - 1`` whatever ``n`` is, so
    a wider validation keeps the plants of a narrower one.
    """
    try:
        check_validation_plants(n)
    except ValueError as e:
        raise ValueError(f"the validation's drawn plants {e}") from None
    prof = get_profile(profile)
    nominal = params if params is not None else prof.nominal
    spread = (prof if prof.randomized else get_profile(prof.spread or "randomized")).with_nominal(nominal)
    return [nominal, *(spread.sample(np.random.default_rng(VALIDATION_PLANT_SEED + i)) for i in range(n))]


def randomized_params(profile: Profile, n: int = N_RANDOM_PLANTS) -> list[AeroParams]:
    """The fixed, seeded set of plants of a randomised profile in the protocol."""
    return [profile.sample(np.random.default_rng(PLANT_SEED + i)) for i in range(n)]


#: the names of 0.4 (a plant's parameters were "plants"), for one release
__getattr__ = renamed_attributes(
    __name__, {"randomized_plants": "randomized_params", "validation_plants": "validation_params"}
)
