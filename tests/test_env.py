import math
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import halfquad_gym  # noqa: F401  (registers the env)
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.metrics import step_metrics
from halfquad_gym.params import AeroParams, get_profile
from halfquad_gym.references import LabSquare, Step

PROFILES = ["ideal", "lab", "randomized"]


@pytest.mark.parametrize("profile", PROFILES)
def test_gymnasium_check_env_no_warnings(profile):
    env = gym.make("HalfQuadYaw-v1", profile=profile, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("profile", PROFILES)
def test_sb3_check_env_no_warnings(profile):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(HalfQuadYawEnv(profile=profile), warn=True)


@pytest.mark.parametrize("dt", [0.002, 0.01, 0.02, 0.05])
@pytest.mark.parametrize("seconds", [5.0, 20.0, 60.0])
def test_episode_length_is_episode_seconds_over_dt(dt, seconds):
    env = gym.make("HalfQuadYaw-v1", profile="ideal", dt=dt, episode_seconds=seconds)
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)
    n, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(a)
        n += 1
        assert not terminated and n <= round(seconds / dt)
    assert n == round(seconds / dt) and info["time"] == pytest.approx(seconds)
    # the user's explicit limit still wins
    short = gym.make("HalfQuadYaw-v1", profile="ideal", dt=dt, episode_seconds=seconds, max_episode_steps=7)
    short.reset(seed=0)
    assert [short.step(a)[3] for _ in range(7)][-1] is True


def test_registration():
    env = gym.make("HalfQuadYaw-v1")
    assert env.spec.max_episode_steps is None
    assert isinstance(env.unwrapped, HalfQuadYawEnv) and env.unwrapped.profile == "lab"
    env2 = gym.make("halfquad_gym:HalfQuadYaw-v1", profile="ideal", dt=0.01)
    assert env2.unwrapped.dt == 0.01


def test_make_without_import_in_fresh_process():
    import subprocess
    import sys

    code = "import gymnasium as gym; e = gym.make('halfquad_gym:HalfQuadYaw-v1'); print(e.reset(seed=0)[0].shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(5,)"
    # Gymnasium 1.x loads no plugins: the bare id needs the import (or the module prefix above), as the docs say
    bare = (
        "import gymnasium as gym\ntry:\n    gym.make('HalfQuadYaw-v1')\n"
        "except gym.error.NameNotFound:\n    print('not found')"
    )
    out = subprocess.run([sys.executable, "-c", bare], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "not found"


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    traj = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        traj.append(np.append(obs, [r, info["yaw"]]))
    return traj


@pytest.mark.parametrize("profile", PROFILES)
def test_seeding(profile):
    acts = np.random.default_rng(0).uniform(-1, 1, 200)
    env = HalfQuadYawEnv(profile=profile)
    a = rollout(env, 11, acts)
    b = rollout(env, 11, acts)
    c = rollout(HalfQuadYawEnv(profile=profile), 12, acts)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_non_finite_action_raises_and_keeps_state():
    env = HalfQuadYawEnv()
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.7], dtype=np.float32))
    before = (env.plant.state, env._k, env._track, env._meas)
    rng_state = env.np_random.bit_generator.state
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([bad], dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        env.step(np.array([0.1, 0.2]))
    assert (env.plant.state, env._k, env._track, env._meas) == before
    assert env.np_random.bit_generator.state == rng_state


def test_out_of_box_action_is_clipped_and_reported():
    env = HalfQuadYawEnv(profile="ideal")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([3.0]))
    assert info["action_clipped"] and info["voltage"] == 24.0
    env2 = HalfQuadYawEnv(profile="ideal")
    env2.reset(seed=0)
    _, _, _, _, info2 = env2.step(np.array([1.0]))
    assert not info2["action_clipped"] and info2["yaw"] == info["yaw"]


def test_info_keys_after_reset_and_step():
    env = HalfQuadYawEnv()
    _, info = env.reset(seed=0)
    for k in ("yaw", "yaw_rate", "voltage", "reference", "time"):
        assert k in info
    _, _, _, _, info = env.step(np.array([0.2]))
    assert info["time"] == pytest.approx(0.02) and info["voltage"] == pytest.approx(0.2 * 24)


def test_observation_is_what_the_hardware_measures():
    env = HalfQuadYawEnv(profile="lab", schedule=Step(final=0.5))
    obs, info = env.reset(seed=0, options={"initial_yaw": 0.1})
    q = get_profile("lab").nominal.encoder_resolution
    assert info["yaw"] == 0.1
    assert obs[0] == pytest.approx(0.5 - round(0.1 / q) * q, abs=1e-6)
    assert obs[2] == 0.0  # no setpoint change yet: the observation holds no absolute angle
    ideal = HalfQuadYawEnv(profile="ideal", schedule=Step(final=0.5))
    obs, info = ideal.reset(seed=0)
    obs, *_ = ideal.step(np.array([0.5]))
    assert obs[1] == pytest.approx(ideal.plant.state.omega, abs=1e-6)  # perfect gyro
    assert obs[3] == pytest.approx(0.5)


def test_integral_resets_on_new_setpoint():
    env = HalfQuadYawEnv(profile="ideal", schedule=LabSquare(half_period=1.0))
    obs, _ = env.reset(seed=0)
    for _ in range(49):
        obs, *_ = env.step(np.array([0.0]))
    assert obs[4] == pytest.approx(0.0)  # error is zero at -45 deg
    assert obs[2] == 0.0
    obs, *_ = env.step(np.array([0.0]))  # t = 1.0 s: new setpoint, integral restarts
    assert obs[4] == pytest.approx(math.radians(90) * 0.02, rel=1e-5)
    assert obs[2] == pytest.approx(math.radians(90))  # the step, seen once
    obs, *_ = env.step(np.array([0.0]))
    assert obs[2] == 0.0


def test_truncation_and_no_termination():
    env = HalfQuadYawEnv(episode_seconds=1.0)
    env.reset(seed=0)
    for k in range(50):
        _, _, term, trunc, _ = env.step(np.array([1.0]))
        assert not term
        assert trunc == (k == 49)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown profile"):
        HalfQuadYawEnv(profile="real")
    with pytest.raises(ValueError, match="dt"):
        HalfQuadYawEnv(dt=0.0)
    with pytest.raises(ValueError, match="unknown schedule"):
        HalfQuadYawEnv(schedule="zigzag")
    with pytest.raises(ValueError, match="render_mode"):
        HalfQuadYawEnv(render_mode="ascii")
    with pytest.raises(ValueError, match="unknown reset option"):
        HalfQuadYawEnv().reset(options={"yaw": 1.0})


def test_params_replace_profile_values():
    p = replace(get_profile("ideal").nominal, Dy=0.05)
    env = HalfQuadYawEnv(profile="lab", params=p)
    assert env.plant_params.Dy == 0.05


def test_randomized_draws_new_plants_per_episode():
    env = HalfQuadYawEnv(profile="randomized")
    env.reset(seed=0)
    p1 = env.plant_params
    env.reset()
    p2 = env.plant_params
    env.reset(seed=0)
    assert p1 != p2 and env.plant_params == p1


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    Jy=st.floats(0.005, 0.1),
    Dy=st.floats(0.0, 0.1),
    Kyp=st.floats(-0.01, -0.0005),
    fc=st.floats(0.0, 0.03),
    extra=st.floats(0.0, 0.02),
    lag=st.one_of(st.just(0.0), st.floats(1e-4, 0.5)),
    dt=st.floats(0.001, 0.1),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.floats(-3, 3), min_size=5, max_size=60),
)
def test_property_finite_and_inside_space(Jy, Dy, Kyp, fc, extra, lag, dt, seed, actions):
    p = AeroParams(
        Jy=Jy,
        Dy=Dy,
        Kyp=Kyp,
        coulomb_friction=fc,
        static_friction=fc + extra,
        thrust_lag=lag,
        encoder_counts=4096,
        gyro_noise_std=0.01,
        gyro_bias_std=0.01,
    )
    env = HalfQuadYawEnv(params=p, dt=dt, episode_seconds=100.0)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, r, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        assert env.observation_space.contains(obs)
        assert np.isfinite(r) and -1.15 - 1e-12 <= r <= 0.25  # the documented range
        assert all(np.isfinite(info[k]) for k in ("yaw", "yaw_rate", "voltage"))


def test_render_rgb_array_headless():
    env = HalfQuadYawEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([0.5]))
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert frame.std() > 0
    env.close()


def guide_pd_lab_square(profile, dt):
    env = HalfQuadYawEnv(profile=profile, dt=dt, schedule="lab_square", episode_seconds=20.0)
    obs, info = env.reset(seed=0)
    t, y, u = [0.0], [info["yaw"]], []
    for _ in range(env.n_steps):
        v = 43.2128 * obs[0] - 12.8045 * obs[1]
        obs, _, _, _, info = env.step(np.array([v / 24.0]))
        t.append(info["time"])
        y.append(info["yaw"])
        u.append(info["voltage"])
    t, y, u = np.array(t), np.array(y), np.array(u + [u[-1]])
    m = t >= 10.0 - 1e-9
    return step_metrics(t[m], y[m], -math.pi / 4, math.pi / 4, u=u[m])


def test_lab_test_chain_on_ideal_profile():
    """Guide Fig. 3.3: t_p ~ 1.4 s, PO ~ 5.4 % (4..7.5), e_ss ~ 0, on the ideal plant at 500 Hz."""
    m = guide_pd_lab_square("ideal", 0.002)
    assert m.peak_time_s == pytest.approx(1.4, abs=0.1)
    assert 4.0 <= m.overshoot_pct <= 7.5
    assert m.steady_state_error_deg < 0.01
    assert 0 < m.saturated_time_s < 0.5


@pytest.mark.parametrize("spread", [1e-3, 1.0], ids=["most-near-setpoint", "most-far"])
def test_reward_is_the_documented_sum(spread):
    from halfquad_gym.task import PRECISION_BAND, PRECISION_SCALE, reward

    assert reward(0.0, 0.0, 0.0) == 0.25
    assert reward(math.pi, 1.0, 1.0) == pytest.approx(-1.15, abs=1e-12)
    # the bonus is full within half a degree: only the linear term still pays there
    inside = math.radians(0.4)
    assert reward(inside, 0.0, 0.0) == pytest.approx(0.25 - inside / math.pi, abs=1e-15)
    assert PRECISION_BAND == pytest.approx(math.radians(0.5))
    rng = np.random.default_rng(0)
    n = 4000
    e = rng.normal(0, 1, n) * rng.choice([spread * 0.01, spread, 5.0 * spread], n)
    a = rng.uniform(-1, 1, n)
    sat = rng.random(n) < 0.3
    ae = np.minimum(np.abs(e), math.pi)
    x = np.maximum(ae - PRECISION_BAND, 0.0) / PRECISION_SCALE
    want = -ae / math.pi - 0.05 * np.abs(a) - 0.1 * sat + 0.25 * np.exp(-(x**2))
    got = reward(e, a, sat)
    assert np.max(np.abs(got - want)) < 1e-15
    # the batched form is the float form, to a few ulp (numpy's SIMD exp may differ from libm's)
    floats = [reward(float(x), float(y), float(z)) for x, y, z in zip(e, a, sat, strict=True)]
    np.testing.assert_allclose(got, floats, rtol=4e-16 * 8, atol=1e-16)
    assert got.min() >= -1.15 and got.max() <= 0.25


@pytest.mark.parametrize(
    "bad", ["0.5", True, np.bool_(False), None, {"u": 0.5}, 0.5 + 0j, np.array(["0.5"]), np.array([1 + 2j]), [True]]
)
def test_actions_of_the_wrong_type_are_refused_and_change_nothing(bad):
    env = HalfQuadYawEnv()
    env.reset(seed=0)
    env.step(np.array([0.3]))
    before = (env.plant.state, env._k, env._track, env._meas)
    with pytest.raises(ValueError, match="real number or a real array"):
        env.step(bad)
    assert (env.plant.state, env._k, env._track, env._meas) == before


@pytest.mark.parametrize("good", [0.5, 1, np.float32(0.5), [0.5], (0.5,), np.array([[0.5]]), np.int64(0)])
def test_real_numbers_in_any_form_are_actions(good):
    a, b = HalfQuadYawEnv(profile="ideal"), HalfQuadYawEnv(profile="ideal")
    a.reset(seed=0)
    b.reset(seed=0)
    assert a.step(good)[4]["voltage"] == b.step(np.array([float(np.asarray(good).item())]))[4]["voltage"]


def test_step_before_reset_says_to_reset():
    with pytest.raises(RuntimeError, match=r"before reset\(\); call reset\(\) first"):
        HalfQuadYawEnv().step(np.array([0.0]))


@pytest.mark.parametrize(
    "old, new", [("HalfQuadYaw-v0", "HalfQuadYaw-v1"), ("HalfQuadYawHardware-v0", "HalfQuadYawHardware-v1")]
)
def test_v0_is_gymnasiums_deprecated_env_naming_v1(old, new):
    """Gymnasium's version rule: 0.1.0's task is gone, so its name is not registered and Gymnasium itself
    answers with DeprecatedEnv, naming the current version."""
    from gymnasium.error import DeprecatedEnv

    assert old not in gym.registry and new in gym.registry
    with pytest.warns(DeprecationWarning, match="upgrading to version `v1`"):
        with pytest.raises(DeprecatedEnv, match=f"Please use `{new}` instead"):
            gym.make(old)


def test_reward_weights_shape_the_terms_and_leave_the_task_alone():
    """The hold term is ``hold |a| bonus``: ``hold |a|`` within half a degree, ``hold |a| / e`` one scale beyond."""
    from halfquad_gym.task import PRECISION_BAND, PRECISION_SCALE, RewardWeights, reward

    w = RewardWeights(hold=0.3)
    for e in (0.0, math.radians(0.4), -math.radians(0.2)):
        assert reward(e, 0.5, 0.0, weights=w) - reward(e, 0.5, 0.0) == pytest.approx(-0.15, abs=1e-15)
    far = PRECISION_BAND + PRECISION_SCALE  # bonus exp(-1)
    assert reward(far, -0.5, 0.0, weights=w) - reward(far, -0.5, 0.0) == pytest.approx(-0.15 / math.e, abs=1e-15)
    assert reward(math.pi, 1.0, 1.0, weights=w) == pytest.approx(reward(math.pi, 1.0, 1.0), abs=1e-26)
    # every other weight scales its own term; the defaults are the task's to the bit
    x = RewardWeights(effort=0.2, saturation=0.0, precision=1.0)
    assert reward(0.0, -0.5, 1.0, weights=x) == pytest.approx(1.0 - 0.1, abs=1e-15)
    rng = np.random.default_rng(1)
    e, a, s = rng.normal(0, 0.1, 500), rng.uniform(-1, 1, 500), rng.random(500) < 0.5
    np.testing.assert_array_equal(reward(e, a, s, weights=RewardWeights()), reward(e, a, s))


def test_shaped_env_pays_the_hold_term_and_keeps_its_physics():
    """Same plant, same observations; the reward differs by exactly the hold term."""
    from halfquad_gym.task import PRECISION_BAND, PRECISION_SCALE

    plain = HalfQuadYawEnv(schedule="lab_square")
    shaped = HalfQuadYawEnv(schedule="lab_square", reward_weights={"hold": 0.5})
    o1, _ = plain.reset(seed=3)
    o2, _ = shaped.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(300):
        a = rng.uniform(-0.3, 0.3, 1)
        o1, r1, *_, i1 = plain.step(a)
        o2, r2, *_, i2 = shaped.step(a)
        np.testing.assert_array_equal(o1, o2)
        x = max(abs(i1["reference"] - i1["yaw"]) - PRECISION_BAND, 0.0) / PRECISION_SCALE
        assert r2 - r1 == pytest.approx(-0.5 * abs(float(a[0])) * math.exp(-(x**2)), abs=1e-12)


def test_the_overshoot_term_pays_beyond_the_setpoint_on_the_far_side_only():
    """``- overshoot min(past / 2 deg, 1)``: nothing on the approach side or without a side,
    linear for the first 2 deg past the setpoint, then flat."""
    from halfquad_gym.task import PRECISION_SCALE, RewardWeights, approach_side, reward

    w = RewardWeights(overshoot=0.4)
    one = math.radians(1.0)
    for side in (1.0, -1.0):
        e_short, e_past = side * one, -side * one  # error r - psi: short of it keeps the approach's sign
        assert reward(e_short, 0.2, 0.0, weights=w, approach=side) == reward(e_short, 0.2, 0.0)
        assert reward(e_past, 0.2, 0.0, weights=w, approach=side) - reward(e_past, 0.2, 0.0) == pytest.approx(
            -0.4 * one / PRECISION_SCALE, abs=1e-15
        )
        far = -side * math.radians(5.0)
        assert reward(far, 0.0, 0.0, weights=w, approach=side) - reward(far, 0.0, 0.0) == pytest.approx(-0.4, abs=1e-15)
        assert reward(e_past, 0.2, 0.0, weights=w, approach=0.0) == reward(e_past, 0.2, 0.0)
    assert approach_side(0.3) == 1.0 and approach_side(-0.3) == -1.0 and approach_side(0.0) == 0.0
    e = np.array([-0.1, -0.01, 0.0, 0.01, 0.1])
    side = np.array([1.0, 1.0, 1.0, -1.0, -1.0])
    got = reward(e, np.zeros(5), np.zeros(5), weights=w, approach=side) - reward(e, np.zeros(5), np.zeros(5))
    np.testing.assert_allclose(got, -0.4 * np.minimum(np.abs(e) / PRECISION_SCALE, 1.0) * (e != 0), atol=1e-15)


def test_shaped_env_pays_overshoot_against_the_side_each_step_is_approached_from():
    """On lab_square (+45 deg from -45, then back), the shaped reward differs from the task's by the
    overshoot term, with the side taken from the error at each new setpoint."""
    from halfquad_gym.task import PRECISION_SCALE

    plain = HalfQuadYawEnv(schedule="lab_square")
    shaped = HalfQuadYawEnv(schedule="lab_square", reward_weights={"overshoot": 0.3})
    plain.reset(seed=5)
    _, info = shaped.reset(seed=5)
    side = math.copysign(1.0, info["reference"] - info["yaw"]) if info["reference"] != info["yaw"] else 0.0
    ref, paid, e = info["reference"], 0, info["reference"] - info["yaw"]
    rng = np.random.default_rng(5)
    for _ in range(plain.n_steps):
        a = np.clip([3.0 * e + rng.normal(0, 0.2)], -1, 1)  # a high gain without damping: it overshoots
        _, r1, *_, i1 = plain.step(a)
        _, r2, *_, i2 = shaped.step(a)
        e = i2["reference"] - i2["yaw"]
        if i2["reference"] != ref:
            ref, side = i2["reference"], math.copysign(1.0, e)
        want = -0.3 * min(max(-side * e, 0.0) / PRECISION_SCALE, 1.0)
        assert r2 - r1 == pytest.approx(want, abs=1e-12)
        paid += want < 0
    assert paid > 100


def test_the_late_term_pays_exactly_its_weight_where_a_period_sets_a_late_peak():
    from halfquad_gym.task import RewardWeights, reward

    w = RewardWeights(late=0.3)
    for e, a in ((0.01, 0.2), (-0.5, -1.0), (0.0, 0.0)):
        assert reward(e, a, 0.0, weights=w, late=True) - reward(e, a, 0.0) == pytest.approx(-0.3, abs=1e-15)
        assert reward(e, a, 0.0, weights=w, late=False) == reward(e, a, 0.0)
        assert reward(e, a, 0.0, late=True) == reward(e, a, 0.0)  # the task's weight is 0
    got = reward(np.zeros(3), np.zeros(3), np.zeros(3), weights=w, late=np.array([True, False, True]))
    np.testing.assert_array_equal(got - reward(np.zeros(3), np.zeros(3), np.zeros(3)), [-0.3, 0.0, -0.3])


def test_shaped_env_pays_the_late_term_where_the_yaw_sets_a_new_peak_after_the_peak_time_spec():
    """On lab_square, with a slow, creeping controller: the shaped reward differs from the
    task's by ``- late`` exactly in the periods that ``step_metrics`` would see as a new
    furthest point more than 2 s after the setpoint changed, once the yaw was within the
    e_ss spec of it, as tracked here from ``info``."""
    from halfquad_gym.specs import LAB_SPECS

    plain = HalfQuadYawEnv(profile="ideal", schedule="lab_square")  # no friction to stop the creep
    shaped = HalfQuadYawEnv(profile="ideal", schedule="lab_square", reward_weights={"late": 0.7})
    plain.reset(seed=4)
    _, info = shaped.reset(seed=4)
    ref, t_change = info["reference"], 0.0
    side = math.copysign(1.0, ref - info["yaw"]) if ref != info["yaw"] else 0.0
    peak = side * info["yaw"]
    paid = early = far = 0
    e = ref - info["yaw"]
    for _ in range(plain.n_steps):
        a = np.clip([0.3 * e], -0.15, 0.15)  # weak and bounded: the yaw is still creeping on after 2 s
        _, r1, *_, i1 = plain.step(a)
        _, r2, *_, i2 = shaped.step(a)
        e = i2["reference"] - i2["yaw"]
        if i2["reference"] != ref:  # a new setpoint: its response starts here
            ref, t_change, side = i2["reference"], i2["time"], math.copysign(1.0, e)
            peak = side * i2["yaw"]
        new_peak = side * i2["yaw"] > peak
        close = side * ref - peak <= math.radians(LAB_SPECS.steady_state_error_deg)
        peak = max(peak, side * i2["yaw"])
        overdue = new_peak and i2["time"] - t_change > LAB_SPECS.peak_time_s + 1e-9
        late = overdue and close
        assert r2 - r1 == pytest.approx(-0.7 if late else 0.0, abs=1e-12)
        paid += late
        early += new_peak and not overdue
        far += overdue and not close
    # every kind of new peak happened (early, late but still short of the band, late and needless),
    # and only the needless ones paid
    assert paid > 20 and early > 50 and far > 20, (paid, early, far)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (
            {"hod": 0.1},
            r"unknown reward weight\(s\) \['hod'\]; allowed: \['effort', 'hold', 'late', 'overshoot', "
            r"'precision', 'saturation'\]",
        ),
        ({"hold": -0.1}, "'hold' must be a finite number >= 0, got -0.1"),
        ({"hold": "0.1"}, "'hold' must be a finite number >= 0, got '0.1'"),
        ({"effort": True}, "'effort' must be a finite number >= 0, got True"),
        ({"precision": math.inf}, "'precision' must be a finite number >= 0"),
        ([("hold", 0.1)], "reward_weights must be None, a RewardWeights or a dict"),
    ],
)
def test_bad_reward_weights_are_refused_with_what_is_allowed(bad, match):
    from halfquad_gym.vector import HalfQuadYawVectorEnv

    with pytest.raises(ValueError, match=match):
        HalfQuadYawEnv(reward_weights=bad)
    with pytest.raises(ValueError, match=match):
        HalfQuadYawVectorEnv(2, reward_weights=bad)
