import math

import numpy as np
import pytest

from halfquad_gym.references import (
    BatchSchedule,
    LabSquare,
    RandomSteps,
    Schedule,
    Sine,
    Step,
    make_reference,
)


def test_lab_square_is_the_guide_test():
    s = LabSquare().build(np.random.default_rng(0), 40.0)
    a = math.radians(45)
    assert s.initial_yaw == -a
    assert s.value(0.0) == -a and s.value(9.999) == -a
    assert s.value(10.0) == a and s.value(19.99) == a and s.value(20.0) == -a


def test_sample_on_grid_and_segments():
    s = LabSquare().build(np.random.default_rng(0), 20.0)
    r, seg = s.sample(0.02, 1000)
    assert r[499] < 0 < r[500] and seg[499] == 0 and seg[500] == 1
    assert len(r) == 1001


def test_random_steps_seeded_bounded():
    ref = RandomSteps()
    a = ref.build(np.random.default_rng(1), 60.0)
    b = ref.build(np.random.default_rng(1), 60.0)
    c = ref.build(np.random.default_rng(2), 60.0)
    assert np.array_equal(a.levels, b.levels) and not np.array_equal(a.levels, c.levels)
    assert np.all(np.abs(a.levels) <= math.pi + 1e-12)
    steps = np.abs(np.diff(np.concatenate([[a.initial_yaw], a.levels])))
    assert np.all(steps <= 2 * math.pi)
    holds = np.diff(a.times)
    assert np.all((holds >= 4.0) & (holds <= 8.0))


def test_step_and_sine():
    s = Step(final=1.0, initial=0.5, time=2.0).build(np.random.default_rng(0), 10)
    assert s.value(1.99) == 0.5 and s.value(2.0) == 1.0 and s.initial_yaw == 0.5
    sn = Sine(amplitude=0.5, frequency=0.25).build(np.random.default_rng(0), 10)
    assert sn.value(1.0) == pytest.approx(0.5)


def test_batch_schedule_matches_single():
    rng = np.random.default_rng(3)
    scheds = [RandomSteps().build(rng, 30.0) for _ in range(5)] + [Sine().build(rng, 30.0)]
    bs = BatchSchedule(len(scheds))
    for i, s in enumerate(scheds):
        bs.set(i, s)
    dt = 0.02
    for k in (0, 1, 250, 999, 1500):
        t = np.full(len(scheds), k * dt)
        seg = bs.segment(t, dt)
        got = bs.value(t, seg)
        want = [s.sample(dt, 1500)[0][k] for s in scheds]
        assert np.allclose(got, want, atol=1e-12)


def test_bad_references():
    with pytest.raises(ValueError, match="unknown reference 'square'.*lab_square"):
        make_reference("square")
    with pytest.raises(ValueError, match="build"):
        make_reference(42)
    with pytest.raises(ValueError, match="half_period"):
        LabSquare(half_period=0.0)
    with pytest.raises(ValueError, match="increase"):
        Schedule(np.array([0.0, 0.0]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="max_hold"):
        RandomSteps(min_hold=5.0, max_hold=1.0)
