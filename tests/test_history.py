"""The action history: its formula, the training wrapper, and a trained agent that keeps it in SB3's state."""

import numpy as np
import pytest

from agents.policies.action_history import augment
from agents.training.config import TrainConfig
from agents.training.vec_adapter import ActionHistoryVecEnv, HalfQuadSB3VecEnv
from halfquad_gym.task import OBS

K = 4


def test_the_history_module_needs_no_sb3():
    import subprocess
    import sys

    code = (
        "import sys, agents.policies.action_history; print('stable_baselines3' in sys.modules, 'torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_augment_keeps_the_commands_before_prev_action_newest_first():
    acts = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6]
    h = np.zeros((1, K), np.float32)
    start = np.array([True])
    for k, a in enumerate(acts):
        obs = np.zeros((1, 5), np.float32)
        obs[0, OBS["prev_action"]] = a
        aug, h = augment(obs, h, start)
        start = np.array([False])
        before = acts[:k][::-1][:K]  # the commands before this prev_action, newest first
        assert np.allclose(aug[0, 5:], np.pad(before, (0, K - len(before))), atol=1e-7)
        assert aug[0, OBS["prev_action"]] == pytest.approx(a)
    _, h2 = augment(obs, h, np.array([True]))  # an episode start forgets the old commands
    assert np.allclose(h2[0, 1:], 0.0)


def test_the_training_wrapper_carries_the_commands_it_was_sent():
    env = ActionHistoryVecEnv(HalfQuadSB3VecEnv(3, seed=0, episode_seconds=0.3), K)
    assert env.observation_space.shape == (5 + K,)
    obs = env.reset()
    rng = np.random.default_rng(0)
    sent = []
    for _ in range(40):  # 15 periods an episode: several resets
        a = rng.uniform(-1, 1, size=(3, 1)).astype(np.float32)
        env.step_async(a)
        obs, _, dones, infos = env.step_wait()
        sent.append(a[:, 0])
        assert env.observation_space.contains(obs[0])
        for i in range(3):
            if dones[i]:
                assert np.allclose(obs[i, 5:], 0.0)  # the new episode's history is empty
                term = infos[i]["terminal_observation"]
                assert term.shape == (5 + K,)
                assert np.allclose(term[5:], [sent[-2 - j][i] for j in range(K)], atol=1e-6)
        # mid-episode: prev_action is the last command, and the history holds the ones before it
        for i in np.flatnonzero(~dones):
            assert obs[i, OBS["prev_action"]] == pytest.approx(sent[-1][i], abs=1e-6)
    with pytest.raises(ValueError, match="1 to 100 periods"):
        ActionHistoryVecEnv(HalfQuadSB3VecEnv(1), 0)


def test_a_trained_agent_predicts_with_the_history_it_was_trained_with(tmp_path):
    """The agent's stateful predict on the task's observation equals the model on the wrapper's observation."""
    from agents.policies.agent import TrainedAgent
    from agents.training.sb3 import make_env, make_model

    cfg = TrainConfig(
        algo="ppo", timesteps=64, n_envs=2, action_history=K, hyperparams={"n_steps": 32, "batch_size": 32}
    )
    env = make_env(cfg)
    model = make_model(cfg, env, tmp_path)
    agent = TrainedAgent(model, cfg.dt, cfg)
    plain = env.venv  # the task's own observations, beside the wrapper's
    obs = env.reset()
    state, start = None, np.ones(2, bool)
    for _ in range(30):
        task_obs = obs[:, :5]
        a_agent, state = agent.predict(task_obs, state, start)
        a_model, _ = model.predict(obs, deterministic=True)
        assert np.array_equal(a_agent, a_model)
        env.step_async(a_model)
        obs, _, dones, _ = env.step_wait()
        start = dones
    assert plain.num_envs == 2 and state.shape == (2, K)


def test_bad_histories_are_refused():
    for bad in (-1, 101, 2.5, True):
        with pytest.raises(ValueError, match="action_history must be an integer"):
            TrainConfig(action_history=bad).validate()


def test_training_sees_the_commands_its_profiles_lag_spans():
    from agents.training.config import default_action_history

    assert default_action_history("lab", 0.02) == default_action_history("randomized", 0.02) == 0
    assert default_action_history("aero2", 0.02) == 8 == default_action_history("aero2-randomized", 0.02)
    assert default_action_history("aero2", 0.01) == 16


def test_init_starts_from_an_agents_policy_and_refuses_a_mismatch(tmp_path):
    """``train --init AGENT``: the new model's policy holds the agent's weights, bit for bit."""
    import torch

    from agents.cli import main as cli
    from agents.policies.agent import load_agent
    from agents.training.sb3 import TrainConfig, _load_init, make_env, make_model

    base = [
        "train",
        "--learners",
        "1",
        "--algo",
        "ppo",
        "--timesteps",
        "64",
        "--n-envs",
        "2",
        "--eval-freq",
        "0",
        "--set",
        "n_steps=32",
        "--set",
        "batch_size=32",
        "--profile",
        "aero2",
        "--no-progress",
    ]
    assert cli([*base, "--out", str(tmp_path / "a")]) == 0
    src = next((tmp_path / "a").iterdir()) / "model.zip"
    cfg = TrainConfig(
        algo="ppo",
        profile="aero2",
        n_envs=2,
        action_history=8,
        init=str(src),
        hyperparams={"n_steps": 32, "batch_size": 32},
    )
    env = make_env(cfg)
    model = make_model(cfg, env, tmp_path)
    _load_init(model, cfg)
    want = load_agent(src).model.policy.state_dict()
    assert all(torch.equal(v, want[k]) for k, v in model.policy.state_dict().items())
    with pytest.raises(ValueError, match=r"differs from this run in action_history 8 \(this run: 0\)"):
        _load_init(model, TrainConfig(algo="ppo", action_history=0, init=str(src)))
    with pytest.raises(ValueError, match="differs from this run in algo 'ppo'"):
        _load_init(model, TrainConfig(algo="sac", action_history=8, init=str(src)))
    assert cli([*base, "--out", str(tmp_path / "b"), "--init", str(src)]) == 0
    run = next((tmp_path / "b").iterdir())
    assert TrainConfig.load(run / "config.yaml").init == str(src)
