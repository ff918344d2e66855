"""The task's period, written once (halfquad_gym.core.period): what it computes, and that every
environment (single, vector, JAX and the hardware env's homing) steps through it."""

import math

import gymnasium as gym
import numpy as np
import pytest

from halfquad_gym import core, task
from halfquad_gym.backend import Arrays, Floats
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.hardware import HalfQuadYawHardwareEnv, SimulatedHIL
from halfquad_gym.specs import SATURATION_FRACTION
from halfquad_gym.task import OBS, OBS_NAMES, TASK_WEIGHTS
from halfquad_gym.vector import HalfQuadYawVectorEnv


def test_the_period_clips_holds_counts_saturation_and_observes():
    held = []

    def plant(voltage):
        held.append(voltage)
        # an amplifier that saturates at 20 V, and sensors that read fixed values
        return core.Reading(max(-20.0, min(20.0, voltage)), 0.25, -0.5, 0.3)

    track = core.begin(1.0, 0.0, Floats)
    new, obs, rew, a, clipped, reading = core.period(track, 1.0, False, 1.7, plant, 24.0, 0.02, TASK_WEIGHTS, Floats)
    assert held == [24.0] and a == 1.0 and clipped  # the action clipped to 1, then scaled by the limit
    assert reading.applied == 20.0
    # 20 V < 0.99 * 24 V: no saturation counted; the reward and the track are advance's
    want_track, want_rew = core.advance(track, 1.0, False, 1.0, 0.25, 0.3, False, 0.02, TASK_WEIGHTS, Floats)
    assert new == want_track and rew == want_rew
    assert obs.dtype == np.float32 and obs.shape == (len(OBS_NAMES),)
    assert obs[OBS["error"]] == np.float32(0.75) and obs[OBS["gyro_rate"]] == np.float32(-0.5)
    assert obs[OBS["prev_action"]] == 1.0 and obs[OBS["error_integral"]] == np.float32(0.75 * 0.02)
    # at the limit, the saturation is counted as the metrics count it
    _, _, rew_sat, *_ = core.period(
        track, 1.0, False, 1.0, lambda v: (v, 0.25, -0.5, 0.3), 24.0, 0.02, TASK_WEIGHTS, Floats
    )
    sat = core.advance(track, 1.0, False, 1.0, 0.25, 0.3, True, 0.02, TASK_WEIGHTS, Floats)[1]
    assert rew_sat == sat and sat < want_rew and 24.0 >= SATURATION_FRACTION * 24.0


def test_the_period_on_arrays_is_the_period_on_floats_row_by_row():
    rng = np.random.default_rng(3)
    n = 7
    ref, yaw0, enc, yaw = rng.uniform(-1, 1, (4, n))
    act, rate = rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n)
    moved = rng.random(n) < 0.5
    out = core.period(
        core.begin(ref, yaw0, Arrays),
        ref + 0.1,
        moved,
        act,
        lambda v: core.Reading(np.clip(v, -23.9, 23.9), enc, rate, yaw),
        24.0,
        0.02,
        TASK_WEIGHTS,
        Arrays,
    )
    for i in range(n):
        e, r, y = float(enc[i]), float(rate[i]), float(yaw[i])
        one = core.period(
            core.begin(float(ref[i]), float(yaw0[i]), Floats),
            float(ref[i] + 0.1),
            bool(moved[i]),
            float(act[i]),
            lambda v, e=e, r=r, y=y: (max(-23.9, min(23.9, v)), e, r, y),
            24.0,
            0.02,
            TASK_WEIGHTS,
            Floats,
        )
        np.testing.assert_allclose([x[i] for x in out[0]], list(one[0]), rtol=4e-16, atol=4e-16)
        np.testing.assert_array_equal(out[1][i], one[1])
        assert out[2][i] == pytest.approx(one[2], rel=1e-15, abs=1e-15)
        assert out[3][i] == one[3] and out[4][i] == one[4]


@pytest.fixture
def periods(monkeypatch):
    """Counts the calls of core.period, by the backend they ran on."""
    calls = []
    real = core.period

    def counted(*args, **kwargs):
        calls.append(args[-1])
        return real(*args, **kwargs)

    monkeypatch.setattr(core, "period", counted)
    return calls


def test_the_single_and_the_vector_env_step_through_the_period(periods):
    env = HalfQuadYawEnv()
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.5], dtype=np.float32))
    venv = HalfQuadYawVectorEnv(num_envs=4)
    venv.reset(seed=0)
    venv.step(np.full((4, 1), 0.5, dtype=np.float32))
    assert periods == [Floats] * 3 + [Arrays]


def test_the_jax_env_steps_through_the_period(periods):
    pytest.importorskip("jax")
    from halfquad_gym.jax_env import EpisodeBank, JaxYaw, jnp

    y = JaxYaw(EpisodeBank.draw([0, 1], episode_seconds=1.0))
    y.step(y.params, y.initial(y.params, jnp.arange(2)), jnp.zeros(2))
    assert len(periods) == 1 and periods[0].__name__ == "Jax"


def test_the_hardware_homing_steps_through_the_period_and_builds_no_observation(periods):
    env = HalfQuadYawHardwareEnv(card=SimulatedHIL(virtual_clock=True), schedule="lab_square", episode_seconds=1.0)
    try:
        _, info = env.reset(seed=0)
        homing = len(periods)
        assert homing > 10 and set(periods) == {Floats}  # the homing's periods, from 0 to -45 deg
        assert abs(info["yaw"] - math.radians(-45.0)) <= math.radians(1.0)
        env.step(np.zeros(1, dtype=np.float32))
        assert len(periods) == homing + 1
    finally:
        env.close()


def test_the_observation_columns_are_named_as_the_observation():
    assert task.Columns._fields == OBS_NAMES
    obs = np.arange(10, dtype=np.float32).reshape(2, 5)
    cols = task.columns(obs)
    for name in OBS_NAMES:
        np.testing.assert_array_equal(getattr(cols, name), obs[:, OBS[name]])


def test_the_env_sees_its_plant_through_the_seam_only():
    """The single env names no simulator class: a plant of the seam, with or without the optional members."""
    import halfquad_gym.env as env_module

    assert "SimulatedPlant" not in vars(env_module)
    env = gym.make("HalfQuadYaw-v1", disturbance=[{"kind": "torque_step", "torque": 0.01, "start": 0.0}])
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["disturbance_torque"] == pytest.approx(0.01)
    env.close()
