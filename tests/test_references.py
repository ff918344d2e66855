import math

import numpy as np
import pytest
from scipy import stats

from halfquad_gym.references import (
    LabSquare,
    RandomSteps,
    Schedule,
    ScheduleBatch,
    ScheduleTracker,
    Sine,
    Step,
    draw_schedules,
    make_schedule,
)
from halfquad_gym.streams import Episodes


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
    bs = ScheduleTracker(len(scheds))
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
    with pytest.raises(ValueError, match="unknown schedule 'square'.*lab_square"):
        make_schedule("square")
    with pytest.raises(ValueError, match="build"):
        make_schedule(42)
    with pytest.raises(ValueError, match="half_period"):
        LabSquare(half_period=0.0)
    with pytest.raises(ValueError, match="increase"):
        Schedule(np.array([0.0, 0.0]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="max_hold"):
        RandomSteps(min_hold=5.0, max_hold=1.0)


def test_random_steps_law():
    """The row-parallel draws have the documented law: a uniform start, uniform holds, and
    steps of uniform size and either sign (here without reflection)."""
    ref, duration, n = RandomSteps(max_angle=1e6), 20.0, 3000
    batch = ref.build_batch(np.random.default_rng(0), duration, n)
    rows = [batch.row(i) for i in range(n)]  # each row is a valid Schedule
    holds, moves = [], []
    for s in rows:
        assert s.times[-1] < duration
        holds.extend(np.diff(s.times)[:2])  # the first two always end within 20 s (later ones: only the short)
        moves.extend(np.diff(np.concatenate([[s.initial_yaw], s.levels])))
    holds_, moves_ = np.array(holds), np.array(moves)
    assert np.all((holds_ >= ref.min_hold) & (holds_ <= ref.max_hold))
    assert stats.kstest(holds_, stats.uniform(ref.min_hold, ref.max_hold - ref.min_hold).cdf).pvalue > 1e-3
    size = stats.uniform(ref.min_step, ref.max_step - ref.min_step).cdf
    assert stats.kstest(np.abs(moves_), size).pvalue > 1e-3
    assert stats.binomtest(int((moves_ > 0).sum()), moves_.size).pvalue > 1e-3
    starts = np.array([s.initial_yaw for s in rows])
    assert stats.kstest(starts, stats.uniform(-1e6, 2e6).cdf).pvalue > 1e-3
    wrapped = RandomSteps().build_batch(np.random.default_rng(1), duration, n)
    assert np.all(np.abs(wrapped.levels) <= RandomSteps().max_angle + 1e-12)


def test_each_episode_draws_its_schedule_alone():
    """Row i of a batch is the schedule of episode i alone, whatever the other rows are."""
    seeds = [11, 12, 13]
    for ref in (RandomSteps(), Custom()):
        batch = draw_schedules(ref, Episodes.of(seeds), 20.0)
        for i, s in enumerate(seeds):
            alone = draw_schedules(ref, Episodes.of(s), 20.0).row(0)
            assert np.array_equal(batch.row(i).times, alone.times)
            assert np.array_equal(batch.row(i).levels, alone.levels)
            assert batch.row(i).initial_yaw == alone.initial_yaw
    assert not np.array_equal(batch.row(0).levels, batch.row(1).levels)


class Custom:  # a user reference with build() only
    def build(self, rng, duration):
        return Schedule(np.array([0.0, 1.0]), np.array([0.1, rng.uniform()]))


def test_schedule_batch_round_trip_and_fallback():
    rng = np.random.default_rng(4)
    scheds = [RandomSteps().build(rng, 30.0) for _ in range(4)] + [Sine().build(rng, 30.0), Step().build(rng, 30.0)]
    batch = ScheduleBatch.of(scheds)
    for i, s in enumerate(scheds):
        r = batch.row(i)
        assert np.array_equal(r.times, s.times) and np.array_equal(r.levels, s.levels)
        assert (r.amplitude, r.frequency, r.phase, r.initial_yaw) == (s.amplitude, s.frequency, s.phase, s.initial_yaw)

    b = draw_schedules(Custom(), Episodes.of([0, 1, 2]), 5.0)
    assert b.times.shape == (3, 2) and len(set(b.levels[:, 1])) == 3
    lab = draw_schedules(LabSquare(), Episodes.of([0, 1]), 20.0)
    assert np.array_equal(lab.row(1).levels, LabSquare().build(np.random.default_rng(0), 20.0).levels)


def test_batch_schedule_tracking_equals_stateless_lookup():
    rng = np.random.default_rng(8)
    n, dt, steps = 50, 0.02, 1500
    bs = ScheduleTracker(n)
    idx = np.arange(n)
    bs.load(idx[:40], RandomSteps(min_hold=0.5, max_hold=2.0).build_batch(rng, steps * dt, 40))
    bs.load(idx[40:], ScheduleBatch.of([Sine(frequency=0.3).build(rng, 30.0)] * 10))
    t = np.zeros(n)
    bs.restart(idx, t, dt)
    switches = 0
    for k in range(1, steps + 1):
        t = np.full(n, k * dt)
        changed = bs.tick(t, dt)
        switches += int(changed.sum())
        seg = bs.segment(t, dt)
        assert np.array_equal(bs.seg, seg)
        assert np.array_equal(bs.current(t), bs.value(t, seg))
    assert switches > 40 * 10


def test_schedule_batch_refuses_malformed_rows():
    ok = dict(amplitude=np.zeros(2), frequency=np.zeros(2), phase=np.zeros(2), initial_yaw=np.zeros(2))
    good = np.array([[0.0, 1.0, np.inf], [0.0, 2.0, 3.0]])
    ScheduleBatch(good, np.zeros((2, 3)), **ok)
    bad_times = [
        np.array([[0.1, 1.0, np.inf], [0.0, 2.0, 3.0]]),  # does not start at 0
        np.array([[0.0, 1.0, 1.0], [0.0, 2.0, 3.0]]),  # not increasing
        np.array([[0.0, np.inf, 2.0], [0.0, 2.0, 3.0]]),  # a level after the padding
    ]
    for t in bad_times:
        with pytest.raises(ValueError, match="start at 0, increase strictly"):
            ScheduleBatch(t, np.zeros((2, 3)), **ok)
    with pytest.raises(ValueError, match="levels must be finite"):
        ScheduleBatch(good, np.full((2, 3), np.nan), **ok)
    with pytest.raises(ValueError, match="initial_yaw must hold 2 finite"):
        ScheduleBatch(good, np.zeros((2, 3)), **{**ok, "initial_yaw": np.zeros(3)})
    with pytest.raises(ValueError, match="one shape"):
        ScheduleBatch(good, np.zeros((2, 2)), **ok)


def test_the_tracker_is_named_apart_from_the_data_and_keeps_its_old_name_for_a_release():
    """ScheduleBatch is the schedules' data, ScheduleTracker the vector env's tracker of their levels;
    the tracker's 0.4 name, BatchSchedule (the same words swapped), still works with a warning."""
    import halfquad_gym.references as references

    with pytest.warns(DeprecationWarning, match="BatchSchedule is deprecated.*use ScheduleTracker"):
        old = references.BatchSchedule
    assert old is ScheduleTracker


def test_reference_is_the_setpoint_and_schedule_how_it_is_drawn_with_0_4s_names_for_one_release():
    """One name for one thing: ``schedule=`` (and the reset option ``schedule``) picks how the reference is
    drawn; ``info["reference"]`` is the setpoint in rad.  0.4's ``reference=`` still works, warning, and draws
    the same episode."""
    import gymnasium as gym

    import halfquad_gym  # noqa: F401
    from halfquad_gym import references
    from halfquad_gym.vector import HalfQuadYawVectorEnv

    new = gym.make("HalfQuadYaw-v1", schedule="lab_square")
    with pytest.warns(DeprecationWarning, match=r"HalfQuadYaw-v1\(reference=\) is deprecated .* use schedule="):
        old = gym.make("HalfQuadYaw-v1", reference="lab_square")
    assert isinstance(old.unwrapped.config.schedule, LabSquare)
    a, b = new.reset(seed=3)[1], old.reset(seed=3)[1]
    assert a["reference"] == b["reference"] == -np.pi / 4  # the setpoint, rad: lab_square starts at -45 deg
    with pytest.warns(DeprecationWarning, match=r"options\['reference'\] is deprecated .* use options\['schedule'\]"):
        via_old = new.reset(seed=3, options={"reference": "step"})[1]
    assert via_old["reference"] == new.reset(seed=3, options={"schedule": "step"})[1]["reference"]
    venv = HalfQuadYawVectorEnv(2)
    with pytest.warns(DeprecationWarning, match=r"options\['reference'\]"):
        venv.reset(seed=0, options={"reference": "lab_square"})
    with pytest.raises(ValueError, match="schedule and reference .* were both given; give schedule alone"):
        gym.make("HalfQuadYaw-v1", schedule="step", reference="step")
    for was, now in (("REFERENCES", "SCHEDULES"), ("make_reference", "make_schedule"), ("Reference", "ScheduleKind")):
        with pytest.warns(DeprecationWarning, match=f"references.{was} is deprecated .* use {now}"):
            assert getattr(references, was) is getattr(references, now)
