"""HalfQuadYawHardware-v1: the env's API, its reset's homing (halfquad_gym.hardware.homing) and the
protocol on it.

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import math
import re
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from hardware_helpers import assert_safe, card

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.benchmark import run_protocol
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.hardware import (
    HalfQuadYawHardwareEnv,
    HardwareConfig,
    HardwarePlant,
    HomingError,
    SafetyTrip,
)
from halfquad_gym.params import get_profile


def test_hardware_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("HalfQuadYawHardware-v1", card=card(), schedule="lab_square", episode_seconds=2.0)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_hardware_env_info_and_reset_homes_to_the_initial_yaw():
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c, schedule="lab_square", episode_seconds=1.0)
    obs, info = env.reset(seed=0)
    assert abs(info["yaw"] - math.radians(-45)) <= math.radians(2.0)  # homed from 0 deg, at rest
    assert abs(info["yaw_rate"]) < math.radians(2.0) and info["yaw"] == info["measured_yaw"]
    assert {"missed_deadlines", "lateness_s"} <= set(info)
    for _ in range(50):
        obs, r, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
    assert trunc and c._motor_voltage() == 0.0  # 0 V at truncation
    env.close()
    assert_safe(c.record())


def test_homing_that_cannot_settle_raises_and_leaves_zero_volts():
    c = card()
    cfg = replace(HardwareConfig(), homing_timeout=0.3)
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, schedule="lab_square")
    with pytest.raises(HomingError, match="homing to -45.0 deg did not settle"):
        env.reset(seed=0)
    assert c._motor_voltage() == 0.0
    env.close()
    assert_safe(c.record())


def test_default_homing_meets_the_tolerance_where_the_lqi_baseline_stalls():
    """Why the built-in homing is its own servo and not the LQI baseline: on ``lab`` the
    LQI (tuned for e_ss <= 2 deg, integral within 0.9 deg only) stops about 1 deg short
    of a target 30 deg away, outside the 0.5 deg homing tolerance, while the servo gets
    there.  The LQI can still home through ``homing=``, where a looser tolerance suits."""
    target = math.radians(30.0)
    cfg = replace(HardwareConfig(), homing_timeout=8.0)
    env = HalfQuadYawHardwareEnv(card=card(), config=cfg, schedule="lab_square")
    try:
        env.reset(seed=0, options={"initial_yaw": target})
        yaw = env.plant.measure()[0]
        assert abs(yaw - target) <= math.radians(cfg.homing_tolerance_deg)
    finally:
        env.close()
    lqi = make_baseline("lqi", params=get_profile("lab").nominal)
    env = HalfQuadYawHardwareEnv(card=card(), config=cfg, schedule="lab_square", homing=lqi)
    try:
        with pytest.raises(HomingError, match="homing to 30.0 deg did not settle") as err:
            env.reset(seed=0, options={"initial_yaw": target})
        stalled = float(re.search(r"\(yaw (-?[\d.]+) deg\)", str(err.value)).group(1))
        assert 0.5 < 30.0 - stalled < 2.0  # short of the target, within the step spec
    finally:
        env.close()
    loose = replace(cfg, homing_tolerance_deg=2.0)
    env = HalfQuadYawHardwareEnv(card=card(), config=loose, schedule="lab_square", homing=lqi)
    try:
        env.reset(seed=0, options={"initial_yaw": target})  # homes within 2 deg
    finally:
        env.close()


def test_the_benchmark_protocol_runs_on_the_hardware_env():
    """``run_protocol(policy, env=...)``: the seven tests one by one on the device, each homed to its start."""
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c)
    try:
        score = run_protocol(make_baseline("lqi", 0.02), env=env, name="lqi")
    finally:
        env.close()
    assert [r["test"] for r in score.records][:2] == ["lab_square", "step_+10"] and len(score.records) == 7
    assert score.profile == "simulated-card" and score.n_passed == 7
    assert_safe(c.record())


@pytest.mark.parametrize("profile", ["lab", "aero2"])
def test_the_hardware_envs_profile_is_its_nominal_model_and_runs_on_says_where(profile):
    """One name for one thing: ``profile`` is the ``profile=`` argument's model, as on every env; where the
    episodes run is ``runs_on``, and a scorecard names that."""
    env = HalfQuadYawHardwareEnv(card=card(), profile=profile)
    try:
        assert env.profile == profile and env.runs_on == "simulated-card" and env.scored_on == "simulated-card"
    finally:
        env.close()
    sim = HalfQuadYawEnv(profile=profile)
    assert sim.profile == profile and sim.runs_on == "simulation" and sim.scored_on == profile


# -- issue 19: the defects found through Quanser's own wrapper ----------------------------


@pytest.mark.parametrize("source", ["encoder_velocity", "gyro"])
def test_the_observation_and_the_checks_use_the_chosen_rate_source(source, tmp_path):
    c = card()
    cfg = replace(HardwareConfig(), rate_source=source, trip_log=str(tmp_path / "trip.csv"))
    with HardwarePlant(0.02, config=cfg, card=c) as p:
        p.reset(0.0)
        for _ in range(30):
            p.apply(8.0)
        _, rate = p.measure()
        sample = c._read_sensors()
        expect = c._other_value(3002 if source == "gyro" else 14003, sample)
        scale = 1.0 if source == "gyro" else 2 * math.pi / 4096
        # the gyro has noise, so compare its last reading through the plant's own read of the same channel
        assert rate == pytest.approx(expect * scale, abs=0.05 if source == "gyro" else 1e-9)
    # a gyro on the wrong axis trips the plant only when the gyro is the rate source
    wrong = replace(cfg, gyro_channel=3001)
    with HardwarePlant(0.02, config=wrong, card=card()) as p:
        if source == "gyro":
            with pytest.raises(SafetyTrip, match="gyro rate"):
                for _ in range(200):
                    p.apply(10.0)
        else:
            for _ in range(200):
                p.apply(10.0)


def test_hardware_env_names_its_own_keywords_when_one_is_wrong():
    """A misspelt keyword fails before any card opens, and the message lists card, board,
    voltage_limit, config and homing beside the task's keywords."""
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['bogus'\]") as err:
        gym.make("HalfQuadYawHardware-v1", bogus=1)
    for word in ("card", "board", "voltage_limit", "config", "homing", "profile", "schedule"):
        assert f"'{word}'" in str(err.value)


# -- one description per device, and the renamed keywords ----------------------------------
