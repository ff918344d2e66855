import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

from agents.training.vec_adapter import HalfQuadSB3VecEnv


def test_sb3_vec_env_api_and_same_step_autoreset():
    env = VecMonitor(
        VecCheckNan(HalfQuadSB3VecEnv(3, seed=0, profile="lab", episode_seconds=0.1), raise_exception=True)
    )
    obs = env.reset()
    assert obs.shape == (3, 5) and env.observation_space.contains(obs[0])
    for _ in range(5):
        obs, rew, done, infos = env.step(np.full((3, 1), 0.3, dtype=np.float32))
        assert rew.shape == (3,) and rew.dtype == np.float32
    assert done.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (5,)
        assert "episode" in info  # VecMonitor saw the episode end
        assert info["time"] == 0.0  # the returned obs is already the reset one
    with pytest.raises(ValueError, match="found nan in actions"):  # SB3's own check
        env.step(np.array([[0.0], [np.nan], [0.0]], dtype=np.float32))
    raw = HalfQuadSB3VecEnv(3, seed=0)
    raw.reset()
    with pytest.raises(ValueError, match=r"sub-environment\(s\) \[1\]"):  # ours, below it
        raw.step(np.array([[0.0], [np.nan], [0.0]], dtype=np.float32))


def test_seeded_resets_are_reproducible():
    a, b = HalfQuadSB3VecEnv(2, seed=5), HalfQuadSB3VecEnv(2, seed=5)
    assert np.array_equal(a.reset(), b.reset())
    acts = np.random.default_rng(0).uniform(-1, 1, (20, 2, 1)).astype(np.float32)
    for x in acts:
        assert np.array_equal(a.step(x)[0], b.step(x)[0])
    assert a.get_attr("dt") == [0.02, 0.02] and a.env_is_wrapped(object) == [False, False]
