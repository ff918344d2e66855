import math

import gymnasium as gym
import numpy as np
import pytest

from baselines import make_baseline
from halfquad_gym import dynamics
from halfquad_gym.benchmark import run_protocol
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.params import get_profile
from halfquad_gym.plant import Plant, SimulatedPlant, sensor_constants
from halfquad_gym.task import reward


class MeasuredOnly:
    """A plant that, like hardware, does not know its true state: a simulator behind a
    Plant that reports only its sensors."""

    def __init__(self, profile: str, dt: float) -> None:
        self.inner = SimulatedPlant(profile, dt)
        self.dt = dt
        self.closed = False

    @property
    def params(self):
        return self.inner.params

    def reset(self, yaw0, rng):
        self.inner.reset(yaw0, rng)

    def apply(self, voltage):
        return self.inner.apply(voltage)

    def measure(self):
        return self.inner.measure()

    def truth(self):
        return None

    def close(self):
        self.closed = True


def _breaks_the_protocol(cls: type, protocol: type = Plant) -> list[str]:
    """What ``isinstance`` on a ``runtime_checkable`` Protocol leaves unchecked (it checks only that the names
    exist): each property is a property, and each method takes the protocol's positional arguments."""
    import inspect

    problems = []
    for name, want in vars(protocol).items():
        if name.startswith("_"):
            continue
        have = inspect.getattr_static(cls, name, None)
        if isinstance(want, property):
            if not isinstance(have, property):
                problems.append(f"{name} is not a property")
        elif inspect.isfunction(want):
            if not inspect.isfunction(have):
                problems.append(f"{name} is not a method")
                continue
            wanted = len(inspect.signature(want).parameters) - 1  # without self
            params = list(inspect.signature(have).parameters.values())[1:]
            required = sum(p.default is inspect.Parameter.empty and p.kind != p.VAR_POSITIONAL for p in params)
            takes = len(params) if not any(p.kind == p.VAR_POSITIONAL for p in params) else math.inf
            if not required <= wanted <= takes:
                problems.append(f"{name} takes {required} to {takes} arguments, the protocol passes {wanted}")
    return problems


def test_every_plant_keeps_the_protocol_s_members_and_arguments():
    from halfquad_gym.hardware.plant import HardwarePlant

    for cls in (SimulatedPlant, MeasuredOnly, HardwarePlant):
        assert _breaks_the_protocol(cls) == [], cls
    assert SimulatedPlant("lab", 0.02).dt == 0.02 and MeasuredOnly("lab", 0.02).dt == 0.02  # the data member

    class Wrong:  # every name there, so isinstance passes; the members are the wrong kinds
        dt = 0.02

        def params(self):
            return None

        def reset(self):
            pass

        def apply(self, voltage, extra):
            return voltage

        measure = property(lambda self: (0.0, 0.0))
        truth = close = lambda self: None  # right: methods of no arguments

    assert isinstance(Wrong(), Plant)
    assert _breaks_the_protocol(Wrong) == [
        "params is not a property",
        "reset takes 0 to 0 arguments, the protocol passes 2",
        "apply takes 2 to 2 arguments, the protocol passes 1",
        "measure is not a method",
    ]


def test_simulated_plant_is_a_plant_and_follows_the_dynamics():
    lab = get_profile("lab").nominal
    plant = SimulatedPlant("lab", 0.02)
    with pytest.raises(RuntimeError, match="reset"):
        plant.measure()
    plant.reset(0.3, np.random.default_rng(0))
    coef, state = dynamics.plant_coefficients(lab, 0.02), dynamics.rest_state(0.3)
    for u in (30.0, -5.0, 0.1, 12.0):
        applied = plant.apply(u)
        state, want = dynamics.step(coef, state, u)
        assert applied == want == max(-24.0, min(24.0, u))
        assert plant.truth() == (state.psi, state.omega)
        enc, _ = plant.measure()
        assert abs(enc - state.psi) <= lab.encoder_resolution / 2 + 1e-15


def test_batch_plant_validates_before_it_changes_anything():
    plant = SimulatedPlant("randomized", 0.02, num=3)
    plant.reset(np.zeros(3), np.random.default_rng(0))
    before = (list(plant.row_params), plant.state, plant.bias.copy())
    with pytest.raises(ValueError, match="one AeroParams per reset row"):
        plant.reset(np.zeros(2), np.random.default_rng(1), rows=np.array([0, 2]), params=[get_profile("ideal").nominal])
    assert plant.row_params == before[0] and plant.state is before[1] and np.array_equal(plant.bias, before[2])
    with pytest.raises(ValueError, match="num must be"):
        SimulatedPlant("lab", 0.02, num=0)
    with pytest.raises(ValueError, match="for a batch"):
        SimulatedPlant("lab", 0.02).reset(0.0, np.random.default_rng(0), rows=np.array([0]))


def test_env_on_a_plant_without_truth_uses_the_measurements():
    plant = MeasuredOnly("lab", 0.02)
    env = HalfQuadYawEnv(plant=plant, schedule="step")
    obs, info = env.reset(seed=0)
    assert info["yaw"] == info["measured_yaw"]
    for _ in range(20):
        obs, r, _, _, info = env.step(np.array([0.4]))
        enc, gyr = plant.inner.meas
        assert info["yaw"] == enc and info["yaw_rate"] == gyr
        assert info["yaw"] != plant.inner.state.psi  # the encoder's quantum, not the truth
        assert r == reward(info["reference"] - enc, 0.4, 0.0)
    env.close()
    assert plant.closed


def test_env_rejects_a_plant_of_another_period_or_with_params():
    with pytest.raises(ValueError, match="differs from the plant's control period"):
        HalfQuadYawEnv(plant=SimulatedPlant("lab", 0.01), dt=0.02)
    with pytest.raises(ValueError, match="either params"):
        HalfQuadYawEnv(plant=SimulatedPlant("lab", 0.02), params=get_profile("ideal").nominal)


@pytest.mark.parametrize("name", ["pd", "lqi", "kalman-lqi"])
def test_protocol_through_a_single_env_agrees_with_the_batched_pass(name):
    """run_protocol through one env on any plant, test by test, equals the batched vector
    pass on ideal (no sensor noise, so the seeds do not matter) to 1e-9."""
    batched = run_protocol(make_baseline(name), profile="ideal")
    env = HalfQuadYawEnv(plant=SimulatedPlant("ideal", 0.02), episode_seconds=20.0)
    single = run_protocol(make_baseline(name), env=env)
    assert [r["test"] for r in single.records] == [r["test"] for r in batched.records]
    for a, b in zip(single.records, batched.records, strict=True):
        for k in (
            "peak_time_s",
            "overshoot_pct",
            "steady_state_error_deg",
            "saturated_time_s",
            "iae",
            "max_abs_voltage",
            "final_value_deg",
        ):
            assert a[k] == pytest.approx(b[k], abs=1e-9), (a["test"], k)
        assert a["passed"] == b["passed"]
    np.testing.assert_allclose(single.series["yaw"], batched.series["yaw"], rtol=0, atol=1e-9)


def test_protocol_through_a_wrapped_env_needs_twenty_second_episodes():
    short = gym.make("HalfQuadYaw-v1", profile="ideal", dt=0.01, max_episode_steps=1000)  # 10 s
    with pytest.raises(ValueError, match=r"ended after 10 s; every suite needs 20 s"):
        run_protocol(make_baseline("pd", 0.01), env=short)
    ok = gym.make("HalfQuadYaw-v1", profile="ideal", dt=0.01)  # 20 s at any dt
    card = run_protocol(make_baseline("pd", 0.01), env=ok, steps_deg=(45.0,))
    assert len(card.records) == 3 and card.dt == 0.01 and math.isfinite(card.records[0]["iae"])


def test_a_plant_read_after_many_unread_periods_reads_its_stream_at_that_period():
    """A card's plant may step thousands of periods between two readings (a host that sets up
    for seconds before it reads); its noise is still the stream's at that period."""
    read_every, read_late = SimulatedPlant("lab", 0.002), SimulatedPlant("lab", 0.002)
    for p in (read_every, read_late):
        p.reset(0.0, 7)
    read_every.measure(), read_late.measure()
    for _ in range(5000):  # more than a stream block (1024) beyond what was drawn
        read_every.apply(3.0)
        read_every.measure()
        read_late.apply(3.0)
    assert read_late.measure() == read_every.measure()


@pytest.mark.parametrize("window,dt", [(0.02, 0.02), (0.04, 0.02), (0.02, 0.002)])
def test_a_plant_with_a_velocity_window_reads_its_encoders_count_difference(window, dt):
    """The rate of a plant with ``velocity_window``: its encoder's counts of the true yaw, now
    against ``window / dt`` periods ago, per second; one plant and a batch agree."""
    import dataclasses

    from halfquad_gym import sensors

    p = dataclasses.replace(get_profile("lab").nominal, velocity_window=window)
    one, batch = SimulatedPlant(p, dt), SimulatedPlant(p, dt, num=3)
    one.reset(0.3, 5)
    batch.reset(np.array([0.3, 0.3, -1.0]), [5, 5, 6])
    n = round(window / dt)
    q = p.encoder_resolution
    counts = [sensors.encoder(0.3, q)] * (n + 1)
    assert one.measure()[1] == 0.0 and np.all(batch.measure()[1] == 0.0)  # at rest
    volts = np.where(np.arange(300) % 100 < 60, 14.0, -8.0)
    moving = 0
    for u in volts:
        one.apply(float(u))
        batch.apply(np.full(3, u))
        enc, rate = one.measure()
        counts = [*counts[1:], sensors.encoder(one.state.psi, q)]
        assert rate == pytest.approx((counts[-1] - counts[0]) / (n * dt), rel=1e-15, abs=1e-15)
        assert enc == counts[-1]  # no fault: the encoder reads the same counts
        e, r = batch.measure()
        assert e[0] == enc and r[0] == rate and r[1] == rate
        moving += rate != 0.0
    assert moving > 100
    # a row reset mid-run starts at rest: its rate is 0 however the others move
    batch.reset(np.array([2.0]), [9], rows=np.array([2]))
    assert batch.measure(rows=np.array([2]))[1][2] == 0.0
    constants = sensor_constants(batch.row_params, dt)
    assert constants.velocity_periods == n and constants.window == pytest.approx(n * dt)


def test_a_batch_of_plants_with_two_velocity_windows_is_refused():
    import dataclasses

    lab = get_profile("lab").nominal
    plant = SimulatedPlant("lab", 0.02, num=2)
    with pytest.raises(ValueError, match="velocity_window differ"):
        plant.reset(np.zeros(2), [0, 1], params=[dataclasses.replace(lab, velocity_window=w) for w in (0.02, 0.04)])
