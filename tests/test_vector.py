import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import halfquad_gym  # noqa: F401
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.vector import HalfQuadYawVectorEnv


def make(n, **kw):
    return gym.make_vec("HalfQuadYaw-v1", num_envs=n, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_and_spaces():
    v = make(3, profile="lab", dt=0.01)
    single = HalfQuadYawEnv(profile="lab", dt=0.01)
    assert v.single_observation_space == single.observation_space
    assert v.single_action_space == single.action_space
    assert v.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = v.reset(seed=0)
    assert obs.shape == (3, 5) and v.observation_space.contains(obs)
    assert set(info) >= {"yaw", "yaw_rate", "voltage", "reference", "time"}


@pytest.mark.parametrize(
    ("profile", "weights", "reference"),
    [
        ("ideal", None, "lab_square"),
        ("lab", None, "lab_square"),
        ("lab", {"hold": 0.3, "effort": 0.1}, "lab_square"),
        ("lab", {"hold": 0.25, "overshoot": 0.2}, "lab_square"),
        ("ideal", {"overshoot": 0.2}, "sine"),
        ("aero2", {"overshoot": 0.1, "late": 0.5}, "lab_square"),
    ],
)
def test_equivalent_to_single_env(profile, weights, reference):
    """Same physics: each sub-env's true trajectory equals a single env's, deterministic setting."""
    n = 5
    v = make(n, profile=profile, schedule=reference, reward_weights=weights)
    singles = [HalfQuadYawEnv(profile=profile, schedule=reference, reward_weights=weights) for _ in range(n)]
    yaw0 = np.linspace(-1.0, 1.0, n)
    v.reset(seed=0, options={"initial_yaw": yaw0})
    for e, y in zip(singles, yaw0, strict=True):
        e.reset(seed=0, options={"initial_yaw": float(y)})
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(600):
        a = rng.uniform(-1.2, 1.2, (n, 1))
        _, r, _, _, info = v.step(a)
        for j, e in enumerate(singles):
            _, r1, _, _, i1 = e.step(a[j])
            worst = max(worst, abs(i1["yaw"] - info["yaw"][j]), abs(i1["yaw_rate"] - info["yaw_rate"][j]))
            # the reward depends on the true state only: the same to a few ulp
            assert r1 == pytest.approx(r[j], rel=1e-12, abs=1e-15)
    assert worst < 1e-6


@pytest.mark.parametrize("reference", ["lab_square", "sine", "step"], ids=["level-changes", "moving", "one-step"])
def test_reference_step_entry_equals_the_single_env(reference):
    """Observation entry 2, the setpoint's change over the last period, in the vector env's
    three cases (no level changed, some did, a moving reference) and across autoresets."""
    from halfquad_gym.references import LabSquare, Sine, Step

    refs = {"lab_square": LabSquare(half_period=0.3), "sine": Sine(frequency=0.7), "step": Step(final=0.5, time=0.4)}
    ref = refs[reference]
    v = make(1, profile="ideal", schedule=ref, episode_seconds=1.0)  # 50 steps, then an autoreset
    e = HalfQuadYawEnv(profile="ideal", schedule=ref, episode_seconds=1.0)
    obs, _ = v.reset(seed=0)
    o1, _ = e.reset(seed=0)
    seen = [o1[2]]
    assert obs[0, 2] == o1[2] == 0.0
    done = False
    for _ in range(120):
        obs, *_, trunc, _ = v.step(np.zeros((1, 1)))
        if done:  # the vector env's reset step
            o1, _ = e.reset(seed=0)
            done = False
        else:
            o1, _, _, t1, _ = e.step(np.zeros(1))
            done = t1
        assert obs[0, 2] == pytest.approx(o1[2], rel=1e-6, abs=1e-7)
        seen.append(o1[2])
    assert np.count_nonzero(seen) >= (3 if reference == "lab_square" else 1)


def test_next_step_autoreset():
    v = make(2, profile="ideal", episode_seconds=0.1)  # 5 steps
    v.reset(seed=0)
    a = np.full((2, 1), 0.5)
    for _ in range(5):
        obs, r, term, trunc, info = v.step(a)
    assert trunc.all() and info["time"][0] == pytest.approx(0.1)
    obs, r, term, trunc, info = v.step(a)  # the reset step: action ignored
    assert np.all(r == 0.0) and not trunc.any() and not term.any()
    assert np.all(info["time"] == 0.0) and np.all(info["yaw_rate"] == 0.0)
    obs, r, term, trunc, info = v.step(a)
    assert np.all(info["time"] == pytest.approx(0.02))


def test_same_step_autoreset_gives_final_obs():
    v = HalfQuadYawVectorEnv(2, profile="ideal", episode_seconds=0.1, autoreset_mode="SameStep")
    v.reset(seed=0)
    for _ in range(5):
        obs, r, term, trunc, info = v.step(np.full((2, 1), 0.5))
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert np.all(info["time"] == 0.0)  # already reset
    assert np.all(info["final_info"]["time"] == pytest.approx(0.1))


def test_seeding_and_randomization():
    a = make(4, profile="randomized")
    b = make(4, profile="randomized")
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    assert np.array_equal(oa, ob)
    pa = a.unwrapped._params if hasattr(a, "unwrapped") else a._params
    assert len({p.Jy for p in pa}) == 4  # a different plant per sub-env
    oc, _ = b.reset(seed=4)
    assert not np.array_equal(oa, oc)
    b.reset(seed=3)
    for x in np.random.default_rng(0).uniform(-1, 1, (50, 4, 1)):
        assert np.array_equal(a.step(x)[0], b.step(x)[0])


def test_bad_actions_name_the_sub_env():
    v = make(4)
    v.reset(seed=0)
    state = tuple(x.copy() for x in v.plant.state)
    acts = np.zeros((4, 1))
    acts[2] = np.nan
    with pytest.raises(ValueError, match=r"sub-environment\(s\) \[2\]"):
        v.step(acts)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((3, 1)))
    assert all(np.array_equal(x, y) for x, y in zip(v.plant.state, state, strict=True))


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        HalfQuadYawVectorEnv(0)
    with pytest.raises(ValueError, match="unknown reset option"):
        HalfQuadYawVectorEnv(2).reset(options={"foo": 1})
    with pytest.raises(ValueError, match="reset_mask"):
        HalfQuadYawVectorEnv(2).reset(options={"reset_mask": np.array([1, 0])})


def test_partial_reset_mask():
    v = HalfQuadYawVectorEnv(3, profile="ideal", schedule="lab_square")
    v.reset(seed=0)
    for _ in range(10):
        v.step(np.full((3, 1), 0.5))
    _, info = v.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["time"][1] == 0.0 and info["time"][0] == pytest.approx(0.2)


def test_bad_reset_options_change_nothing():
    v = HalfQuadYawVectorEnv(3, profile="randomized")
    v.reset(seed=0)
    for _ in range(5):
        v.step(np.full((3, 1), 0.3))
    params, psi, k = list(v._params), v.plant.state.psi.copy(), v._k.copy()
    with pytest.raises(ValueError, match="unknown schedule 'square'"):
        v.reset(options={"schedule": ["step", "square", "step"]})
    with pytest.raises(ValueError, match="initial_yaw"):
        v.reset(options={"initial_yaw": [0.0, np.nan, 0.0]})
    assert v._params == params and np.array_equal(v.plant.state.psi, psi) and np.array_equal(v._k, k)
    _, _, _, _, info = v.step(np.zeros((3, 1)))
    assert np.all(info["time"] == pytest.approx(0.12))


@pytest.mark.parametrize("profile", ["lab", "randomized", "aero2-randomized"])
def test_sub_env_i_is_the_single_env_seeded_s_plus_i(profile):
    """Each sub-env draws its own episodes: sub-env ``i`` of a vector env reset with
    ``seed=s`` is a single env reset with ``seed=s + i``, and its next episode (an
    autoreset) is the single env's next reset without a seed.  Plants, references, bias
    and noise alike, to a few ulp (the float and the array path may round numpy's and
    libm's exp differently).  Batches of 3 and 70 rows give the same rows."""
    kw = dict(profile=profile, schedule="random_steps", episode_seconds=1.0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (2 * 50 + 1, 70, 1))
    for n in (3, 70):
        v = HalfQuadYawVectorEnv(n, autoreset_mode="SameStep", **kw)
        ov, _ = v.reset(seed=40)
        rows = [ov]
        for k in range(2 * 50):
            ov, *_ = v.step(acts[k, :n])
            rows.append(ov)
        for i in (0, 2):
            e = HalfQuadYawEnv(**kw)
            oe, _ = e.reset(seed=40 + i)
            np.testing.assert_array_max_ulp(rows[0][i], oe, maxulp=4)
            for k in range(2 * 50):
                oe, _, _, trunc, _ = e.step(acts[k, i])
                if trunc:
                    oe, _ = e.reset()
                np.testing.assert_array_max_ulp(rows[k + 1][i], oe, maxulp=4)
    assert not np.array_equal(rows[0][0], rows[0][1])


def test_reset_with_one_seed_per_sub_env():
    v = HalfQuadYawVectorEnv(3, profile="lab")
    o1, _ = v.reset(seed=[7, 8, 9])
    o2, _ = v.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    o3, _ = v.reset(seed=[None, 8, None])
    np.testing.assert_array_equal(o3[1], o1[1])
    for bad in ([1, 2], [1, -2, 3], [1, 2.5, 3], "0", -1):
        with pytest.raises(ValueError, match="seed must be"):
            v.reset(seed=bad)


def test_vector_refuses_what_the_single_env_refuses_and_needs_a_reset():
    v = HalfQuadYawVectorEnv(2)
    with pytest.raises(RuntimeError, match="before reset"):
        v.step(np.zeros((2, 1)))
    with pytest.raises(RuntimeError, match="first reset"):
        v.reset(options={"reset_mask": np.array([True, False])})
    v.reset(seed=0)
    for bad in (np.array([["0.5"], ["0.1"]]), np.array([[True], [False]]), np.array([[1j], [0j]]), None):
        with pytest.raises(ValueError, match="real number or a real array"):
            v.step(bad)
    v.step([[0.5], [0.1]])  # a nested list of reals is fine
