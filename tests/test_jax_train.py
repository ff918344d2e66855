"""Training under jit (``halfquad train --engine jax``): the export, the run directories, the CLI's checks.

A small training of two seeds in one compiled call runs in CI; the learning figures
themselves are benchmarks (``benchmarks/bench_jax_train.py``), not tests.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rejax", reason="needs the jax-train extra")

from agents.policies.mlp import MlpPolicy, load_mlp, save_mlp  # noqa: E402
from agents.training.algos import algorithm  # noqa: E402
from agents.training.config import TrainConfig  # noqa: E402
from agents.training.jax_engine import actor_activation, export_actor  # noqa: E402
from agents.training.jax_recipe import RUN_KEYS, check_jax_hyperparams, load_jax_hyperparams  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _algo(name: str, learner: object = None, **extra: object) -> object:
    """rejax's ``name`` (or ``learner``, a class of the same fields) on a small bank, with the recipe's knobs."""
    import rejax

    from halfquad_gym.jax_env import EpisodeBank, gymnax_env

    env = gymnax_env(EpisodeBank.draw(range(2), profile="lab", episode_seconds=0.2), algorithm(name).rejax_action_dtype)
    hp = load_jax_hyperparams(name)
    model = {k: v for k, v in hp.items() if k not in RUN_KEYS} | extra
    cls = learner or {"ppo": rejax.PPO, "sac": rejax.SAC, "td3": rejax.TD3}[name]
    return cls.create(env=env, env_params=env.default_params, **model), hp


@pytest.mark.parametrize("name", ["ppo", "sac", "td3"])
def test_exported_actor_predicts_what_rejax_acts(name: str) -> None:
    """The numpy MLP gives rejax's deterministic action: the Gaussian's mean clipped (PPO), its tanh (SAC), the
    deterministic actor (TD3); observations normalised by the run's statistics are folded into the first layer."""
    import jax
    import jax.numpy as jnp

    algo, hp = _algo(name, normalize_observations=True)
    ts = algo.init_state(jax.random.PRNGKey(3))
    rng = np.random.default_rng(0)
    rms = ts.obs_rms_state.replace(
        mean=jnp.asarray(rng.normal(size=5), jnp.float32), var=jnp.asarray(rng.uniform(0.5, 2.0, 5), jnp.float32)
    )
    obs = rng.normal(size=(64, 5)).astype(np.float32) * 2.0
    x = algo.normalize_obs(rms, jnp.asarray(obs))
    params = ts.actor_ts.params
    if name == "ppo":
        want = jnp.clip(algo.actor.apply(params, x, method="_action_dist").mean(), -1, 1)
    elif name == "sac":
        want = jnp.tanh(algo.actor.apply(params, x, method="_action_dist").mean())
    else:
        want = algo.actor.apply(params, x)
    policy = export_actor(name, jax.device_get(params), 0.02, actor_activation(name, hp), jax.device_get(rms))
    got, state = policy.predict(obs)
    assert state is None and got.dtype == np.float32 and got.shape == (64, 1)
    np.testing.assert_allclose(got, np.asarray(want), rtol=0, atol=2e-5)


def test_mlp_file_round_trip_and_bad_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    p = MlpPolicy(
        [rng.normal(size=(5, 8)), rng.normal(size=(8, 1))],
        [rng.normal(size=8), rng.normal(size=1)],
        "tanh",
        np.array([-0.5]),
        0.02,
    )
    path = save_mlp(p, tmp_path / "m.npz")
    q = load_mlp(path)
    obs = rng.normal(size=(10, 5))
    assert np.array_equal(p.predict(obs)[0], q.predict(obs)[0]) and q.dt == 0.02 and q.activation == "tanh"
    assert p.predict(obs[0])[0].shape == (1,)
    np.savez(tmp_path / "other.npz", w0=np.zeros((5, 1)))
    with pytest.raises(ValueError, match="not an exported policy"):
        load_mlp(tmp_path / "other.npz")
    with pytest.raises(FileNotFoundError, match="no exported policy"):
        load_mlp(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="unknown activation 'gelu'; allowed"):
        MlpPolicy(p.weights, p.biases, "gelu", p.log_std, 0.02)
    with pytest.raises(ValueError, match="do not chain"):
        MlpPolicy([np.zeros((5, 8)), np.zeros((7, 1))], [np.zeros(8), np.zeros(1)], "tanh", p.log_std, 0.02)


def test_recipe_checks() -> None:
    with pytest.raises(ValueError, match=r"unknown ppo hyperparameter\(s\) \['n_steps'\] for the JAX engine"):
        check_jax_hyperparams("ppo", {**load_jax_hyperparams("ppo"), "n_steps": 256})
    for key in ("normalize_observations", "normalize_rewards"):
        with pytest.raises(ValueError, match=f"{key} cannot run in the JAX engine"):
            check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", [f"{key}=true"]))
    with pytest.raises(ValueError, match="eval_freq must be a positive integer"):
        check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", ["eval_freq=0"]))
    with pytest.raises(ValueError, match="average_steps must be a whole number of environment steps, 0"):
        check_jax_hyperparams("sac", load_jax_hyperparams("sac", ["average_steps=-5"]))
    with pytest.raises(ValueError, match=r"bootstrap_timeouts is for the replay learners \(sac, td3\)"):
        check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", ["bootstrap_timeouts=true"]))
    with pytest.raises(ValueError, match="bootstrap_timeouts is true or false, got 'yes please'"):
        check_jax_hyperparams("td3", load_jax_hyperparams("td3", ["bootstrap_timeouts=yes please"]))
    with pytest.raises(ValueError, match="unknown algorithm 'a2c'"):
        load_jax_hyperparams("a2c")


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600
    )


@pytest.mark.parametrize(
    "args,message",
    [
        (["--engine", "jax", "--device", "cpu"], "--device is for --engine sb3"),
        (["--engine", "jax", "--action-history", "101"], "--action-history: must be an integer in [0, 100]"),
        (["--engine", "jax", "--eval-freq", "0"], "--eval-freq must be a positive number"),
        (["--engine", "jax", "--seed", "1", "--seeds", "0-2"], "not both"),
    ],
)
def test_cli_refuses_what_the_engine_does_not_take(tmp_path: Path, args: list[str], message: str) -> None:
    r = _cli("train", *args, "--out", str(tmp_path), cwd=tmp_path)
    assert r.returncode != 0 and message in r.stderr, r.stderr[-2000:]
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_replay_is_sampled_as_sb3_samples_it_uniformly_with_replacement(name: str) -> None:
    """The engine's off-policy learners draw minibatches as SB3's ``ReplayBuffer.sample``: indices uniform over
    the stored entries, with replacement, so a minibatch may be larger than the entries and never reads an
    empty slot.  Checked by a chi-square test of the drawn indices, on a buffer half filled; and a chunk of
    training keeps the sampler (the buffer's class survives ``train``)."""
    import jax
    import jax.numpy as jnp
    from scipy.stats import chisquare

    from agents.training.jax_engine import uniform_replay

    algo, _ = _algo(
        name,
        buffer_size=64,
        fill_buffer=16,
        batch_size=8,
        total_timesteps=64,
        eval_freq=64,
        skip_initial_evaluation=True,
    )
    algo = algo.replace(eval_callback=lambda algo, ts, rng: ())
    ts = uniform_replay(algo.init_state(jax.random.PRNGKey(0)))
    buf = ts.replay_buffer
    marked = buf.data._replace(reward=jnp.arange(buf.size, dtype=buf.data.reward.dtype))
    buf = buf.extend(jax.tree.map(lambda a: a[:32], marked))  # entries 0..31 hold rewards 0..31
    assert int(buf.num_entries) == 32 and type(buf) is type(ts.replay_buffer)
    drawn = np.asarray(jax.jit(lambda b, k: b.sample(20_000, k))(buf, jax.random.PRNGKey(1)).reward)
    counts = np.bincount(drawn.astype(int), minlength=buf.size)
    assert counts[32:].sum() == 0 and np.all(counts[:32] > 0)
    assert chisquare(counts[:32]).pvalue > 1e-3
    assert len(np.asarray(buf.sample(40, jax.random.PRNGKey(2)).reward)) == 40  # more than the entries
    trained, _ = jax.jit(lambda t: algo.train(train_state=t))(ts)
    assert type(trained.replay_buffer) is type(ts.replay_buffer) and int(trained.replay_buffer.num_entries) == 64


@pytest.mark.parametrize("name", ["sac", "ppo"])
def test_the_averaged_chunk_is_sb3_s_moving_average_of_the_trained_actors(name: str) -> None:
    """``averaged_chunk`` trains exactly as rejax's iterations one by one, and its average is the exponential
    moving average of the actor after each of them (``a = keep a + (1 - keep) p``), computed here in float64."""
    import jax

    from agents.training.jax_engine import averaged_chunk

    extra = {"num_envs": 2, "num_steps": 8, "num_minibatches": 2} if name == "ppo" else {"fill_buffer": 4}
    algo, _ = _algo(name, **extra)
    ts = algo.init_state(jax.random.PRNGKey(5))
    keep = 0.8
    ts_avg, avg = jax.jit(averaged_chunk(algo, 4, keep))((ts, ts.actor_ts.params))
    step = jax.jit(algo.train_iteration)
    want = jax.tree.map(lambda p: np.asarray(p, np.float64), ts.actor_ts.params)
    for _ in range(4):
        ts = step(ts)
        want = jax.tree.map(lambda a, p: keep * a + (1.0 - keep) * np.asarray(p, np.float64), want, ts.actor_ts.params)
    for got, ref, trained, plain in zip(
        jax.tree.leaves(avg),
        jax.tree.leaves(want),
        jax.tree.leaves(ts_avg.actor_ts.params),
        jax.tree.leaves(ts.actor_ts.params),
        strict=True,
    ):
        np.testing.assert_allclose(np.asarray(trained), np.asarray(plain), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(np.asarray(got), ref, rtol=1e-5, atol=1e-6)
    assert int(ts_avg.global_step) == int(ts.global_step) > 0
    moved = [
        np.max(np.abs(np.asarray(p) - a))
        for p, a in zip(jax.tree.leaves(ts.actor_ts.params), jax.tree.leaves(want), strict=True)
    ]
    assert max(moved) > 1e-4  # the actor trained, and the average lags it


def test_a_lin_learning_rate_decays_to_zero_over_the_budget() -> None:
    """``learning_rate=lin_<v>`` falls linearly from ``v`` to 0 over the budget's updates: the default recipe's 983 040
    steps are 120 iterations of 32 x 256, each 10 epochs of 16 minibatches, so 19 200 updates.  Through the engine
    (``compile_program``, one iteration a chunk) on a budget of two iterations, with ``log_std_init``: the program
    starts at that spread, the second chunk still learns and the third (all at rate 0) leaves every weight exactly
    as it was, so the decay counts every update of the budget.  Other learners and bad schedules are refused."""
    import jax

    from agents.training.jax_engine import compile_program
    from agents.training.jax_recipe import learning_rate

    hp = load_jax_hyperparams("ppo", ["learning_rate=lin_0.0003"])
    check_jax_hyperparams("ppo", hp)
    rate = learning_rate("ppo", hp)
    updates = 983040 // (32 * 256) * 10 * 16
    assert [float(rate(n)) for n in (0, updates // 2, updates, updates + 1)] == pytest.approx([3e-4, 1.5e-4, 0, 0])
    assert learning_rate("ppo", load_jax_hyperparams("ppo")) == 0.0003  # a number stays a number
    tiny = {"num_envs": 2, "num_steps": 8, "num_minibatches": 2, "num_epochs": 3, "n_timesteps": 32, "eval_freq": 16}
    hp = {**hp, **tiny, "average_steps": 0, "log_std_init": -1.0}
    check_jax_hyperparams("ppo", hp)
    program = compile_program(TrainConfig(algo="ppo", engine="jax", hyperparams=hp), hp, [3])
    assert program.chunk_steps == 16 and float(learning_rate("ppo", hp)(12)) == 0.0  # 2 x 3 epochs x 2 minibatches
    assert np.asarray(program.carry.actor_ts.params["params"]["action_log_std"]).tolist() == [[-1.0]]
    states = [program.carry]
    for _ in range(3):
        states.append(program.chunk(states[-1]))
    weights = [jax.tree.leaves(ts.actor_ts.params) + jax.tree.leaves(ts.critic_ts.params) for ts in states]
    for before, after, learns in ((0, 1, True), (1, 2, True), (2, 3, False)):
        moved = max(float(np.max(np.abs(a - b))) for a, b in zip(weights[before], weights[after], strict=True))
        assert (moved > 0) == learns, (before, after, moved)
    with pytest.raises(ValueError, match="sac takes a number in the JAX engine"):
        check_jax_hyperparams("sac", load_jax_hyperparams("sac", ["learning_rate=lin_0.001"]))
    with pytest.raises(ValueError, match="give a number or rl-zoo3's lin_<number>"):
        check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", ["learning_rate=exp_0.1"]))
    for bad in ("lin_0", "lin_inf", "lin_nan"):
        with pytest.raises(ValueError, match="the rate to decay from must be a positive number"):
            check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", [f"learning_rate={bad}"]))


def test_log_std_init_sets_only_the_first_spread_of_ppo_s_actions() -> None:
    """``log_std_init`` replaces the actor's ``action_log_std`` at the start and nothing else; a chunk trains from
    it; other learners and values out of range are refused."""
    import jax

    from agents.training.jax_recipe import with_log_std

    algo, _ = _algo("ppo", num_envs=2, num_steps=8, num_minibatches=2)
    plain = algo.init_state(jax.random.PRNGKey(4))
    ts = jax.jit(with_log_std(algo.init_state, -1.0))(jax.random.PRNGKey(4))
    assert np.asarray(plain.actor_ts.params["params"]["action_log_std"]).tolist() == [0.0]
    assert np.asarray(ts.actor_ts.params["params"]["action_log_std"]).tolist() == [-1.0]
    same = jax.tree.map(lambda a, b: bool(np.array_equal(a, b)), plain.critic_ts.params, ts.critic_ts.params)
    assert all(jax.tree.leaves(same))
    feats = plain.actor_ts.params["params"]["features"], ts.actor_ts.params["params"]["features"]
    assert all(jax.tree.leaves(jax.tree.map(lambda a, b: bool(np.array_equal(a, b)), *feats)))
    trained = jax.jit(algo.train_iteration)(ts)
    assert float(np.asarray(trained.actor_ts.params["params"]["action_log_std"])[0]) == pytest.approx(-1.0, abs=0.05)
    check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", ["log_std_init=-0.5"]))
    with pytest.raises(ValueError, match="log_std_init is for ppo's Gaussian actor; sac's"):
        check_jax_hyperparams("sac", load_jax_hyperparams("sac", ["log_std_init=-0.5"]))
    with pytest.raises(ValueError, match=r"log_std_init is a number in \[-5, 1\]"):
        check_jax_hyperparams("ppo", load_jax_hyperparams("ppo", ["log_std_init=high"]))


def test_td3_trains_under_jit_and_exports_its_deterministic_actor(tmp_path: Path) -> None:
    """rejax's TD3 trains on a float64 action space (its float64 exploration noise meets its uniform samples in
    one lax.cond); its actor, averaged (``--average-steps``), still exports to numpy, and the protocol scores it."""
    r = _cli(
        "train",
        "--engine",
        "jax",
        "--algo",
        "td3",
        "--seed",
        "3",
        "--timesteps",
        "4000",
        "--eval-freq",
        "2000",
        "--average-steps",
        "2048",
        "--out",
        str(tmp_path / "runs"),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    # a TD3 iteration is 16 envs x policy_delay 2 = 32 steps: a chunk of 2000 rounds up to 63 iterations
    assert "a chunk is a whole number of td3 iterations: 2016 steps" in r.stderr
    (d,) = (tmp_path / "runs").iterdir()
    cfg = TrainConfig.load(d / "config.yaml")
    assert (cfg.engine, cfg.algo, cfg.seed, cfg.average_steps, cfg.timesteps) == ("jax", "td3", 3, 2048, 4032)
    assert [e["timesteps"] for e in json.loads((d / "evaluations.json").read_text())] == [2016, 4032]
    policy = load_mlp(d / "model.npz")
    assert policy.squash and len(policy.weights) == 3  # rejax's DeterministicPolicy: 64 x 64, tanh out
    action, _ = policy.predict(np.zeros((4, 5), np.float32))
    assert action.shape == (4, 1) and np.all(np.abs(action) <= 1.0)
    assert json.loads((d / "scorecard_final.json").read_text())["summary"]["tests"] == 7


def test_two_seeds_in_one_call_give_run_directories_that_every_command_takes(tmp_path: Path) -> None:
    # one PPO iteration of the recipe is 32 envs x 256 steps: two chunks of one iteration each
    r = _cli(
        "train",
        "--engine",
        "jax",
        "--seeds",
        "0-1",
        "--timesteps",
        "16384",
        "--eval-freq",
        "8192",
        "--out",
        str(tmp_path / "runs"),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    dirs = sorted((tmp_path / "runs").iterdir())
    assert [d.name.split("__")[2] for d in dirs] == ["0", "1"] and all(d.name.endswith("__jax") for d in dirs)
    for seed, d in enumerate(dirs):
        cfg = TrainConfig.load(d / "config.yaml")
        assert (cfg.engine, cfg.algo, cfg.seed, cfg.timesteps) == ("jax", "ppo", seed, 16384)
        evals = json.loads((d / "evaluations.json").read_text())
        assert [e["timesteps"] for e in evals] == [8192, 16384]
        assert all(e["tests"] == 7 and e["validation"]["tests"] == 52 for e in evals)
        for f in ("model.npz", "best_model.npz", "scorecard.json", "scorecard_final.json", "step_response.png"):
            assert (d / f).exists(), f
        card = json.loads((d / "scorecard.json").read_text())
        assert card["summary"]["tests"] == 7
    # the exported model predicts with numpy alone: jax cannot be imported in this process
    code = (
        "import sys; sys.modules['jax'] = None; sys.modules['rejax'] = None\n"
        "from agents.policies.loading import load_policy\n"
        "from halfquad_gym.benchmark import run_protocol\n"
        f"p, dt = load_policy({str(dirs[0] / 'best_model.npz')!r})\n"
        "print(run_protocol(p, profile='lab', dt=dt, record=False).summary()['tests'], dt)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0 and out.stdout.split() == ["7", "0.02"], out.stderr[-2000:]
    r = _cli("eval", "--policy", str(dirs[1]), cwd=tmp_path)
    assert r.returncode == 0 and "lab_square" in r.stdout, r.stderr[-2000:]
    r = _cli("report", *map(str, dirs), cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "| ppo (jax) | lab | 2 |" in r.stdout  # the engines aggregate apart
    r = _cli(
        "compare", "--policies", str(dirs[0] / "best_model.npz"), "lqi", "--out", str(tmp_path / "cmp"), cwd=tmp_path
    )
    assert r.returncode == 0 and (tmp_path / "cmp" / "compare.json").exists(), r.stderr[-2000:]
    # on the simulated card: a policy this short-trained may bang between the limits, which the run stops (3)
    r = _cli(
        "run",
        "--policy",
        str(dirs[0] / "best_model.npz"),
        "--hardware",
        "--simulated-card",
        "--virtual-clock",
        "--csv",
        str(tmp_path / "run.csv"),
        cwd=tmp_path,
    )
    from halfquad_gym.traces import load_csv

    assert r.returncode in (0, 3) and (tmp_path / "run.csv").exists(), r.stderr[-2000:]
    trace = load_csv(tmp_path / "run.csv")  # what the run recorded, whole or up to the trip
    assert f"({len(trace.t)} samples)" in r.stdout and np.all(np.abs(trace.voltage) <= 24.0)
    assert np.allclose(np.diff(trace.t), 0.02, rtol=0, atol=1e-9)  # one sample a period, at the agent's dt
    full = round(20.0 / 0.02) + 1  # --seconds 20: the sample at rest, then one a period
    if r.returncode == 0:  # the whole episode, scored
        assert len(trace.t) == full and "| test |" in r.stdout, r.stdout[-2000:]
    else:  # stopped by the supervisor, the outputs at 0 V: the samples up to the trip, nothing scored
        assert "banging between the limits" in r.stderr and len(trace.t) < full and "| test |" not in r.stdout
    r = _cli("train", "--resume", str(dirs[0]), cwd=tmp_path)
    assert r.returncode != 0 and "cannot be resumed" in r.stderr


def test_the_jax_history_is_the_sb3_history_for_the_same_episodes_and_actions() -> None:
    """``gymnax_with_history`` gives the observations that :func:`agents.policies.action_history.augment` gives
    over the numpy vector env: the task's, then the last commands before ``prev_action``, newest first, 0 at the
    start."""
    import jax
    import jax.numpy as jnp

    from agents.policies.action_history import augment, gymnax_with_history
    from halfquad_gym.jax_env import EpisodeBank, gymnax_env
    from halfquad_gym.vector import HalfQuadYawVectorEnv

    n, k, seeds = 6, 3, list(range(10, 16))
    kw = dict(profile="aero2", episode_seconds=1.0)
    env = gymnax_with_history(gymnax_env(EpisodeBank.draw(seeds, **kw)), k)
    params = env.default_params
    assert env.observation_space(params).shape == (5 + k,)
    task = env.core.initial(params, jnp.arange(n))
    state = (task, jnp.zeros((n, k), jnp.float32))
    obs = jax.vmap(lambda s: env.get_obs(s, params))(state)
    step = jax.jit(jax.vmap(lambda s, a: env.step_env(jax.random.PRNGKey(0), s, a, params)[:2]))
    vec = HalfQuadYawVectorEnv(num_envs=n, **kw)
    o, _ = vec.reset(seed=seeds)
    want, history = augment(o, np.zeros((n, k)), np.ones(n, bool))
    np.testing.assert_allclose(np.asarray(obs), want, rtol=2e-7, atol=1e-7)
    rng = np.random.default_rng(0)
    for _ in range(vec.n_steps - 1):
        a = rng.uniform(-1, 1, n).astype(np.float32)
        obs, state = step(state, jnp.asarray(a))
        o, *_ = vec.step(a[:, None])
        want, history = augment(o, history, np.zeros(n, bool))
        np.testing.assert_allclose(np.asarray(obs), want, rtol=2e-7, atol=1e-7)
    assert np.any(want[:, 5:] != 0.0)


#: a process in which Stable-Baselines3 and torch cannot be imported: what an install of the jax-train extra
#: alone has (a finder that refuses them, so that libraries that probe sys.modules for torch still work)
WITHOUT_SB3 = """
import sys
class Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("stable_baselines3", "torch"):
            raise ImportError(f"No module named {name!r} (refused by the test)")
sys.meta_path.insert(0, Refuse())
from agents.cli import main
code = main(sys.argv[1:])
assert "torch" not in sys.modules and "stable_baselines3" not in sys.modules
sys.exit(code)
"""


def test_ppo_trains_with_the_profiles_action_history_and_predicts_with_it(tmp_path: Path) -> None:
    """On ``aero2`` the JAX engine takes training's default history (its 0.16 s lag: 8 periods), as SB3's;
    the exported actor reads 13 inputs, and the loaded agent keeps the history in its ``state``.  It all runs
    without SB3 and torch, as on an install of the jax-train extra alone."""
    from agents.policies.agent import load_agent

    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            WITHOUT_SB3,
            "train",
            "--engine",
            "jax",
            "--algo",
            "ppo",
            "--profile",
            "aero2",
            "--seed",
            "1",
            "--timesteps",
            "4096",
            "--eval-freq",
            "4096",
            "--out",
            str(tmp_path / "runs"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (d,) = (tmp_path / "runs").iterdir()
    assert TrainConfig.load(d / "config.yaml").action_history == 8
    assert load_mlp(d / "model.npz").weights[0].shape[0] == 13
    agent = load_agent(d / "model.npz")
    action, state = agent.predict(np.zeros((2, 5), np.float32), None, np.ones(2, bool))
    assert action.shape == (2, 1) and state.shape == (2, 8)
    assert json.loads((d / "scorecard_final.json").read_text())["summary"]["tests"] == 7


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_the_time_limit_is_stored_as_a_truncation_that_the_target_bootstraps_through(name: str) -> None:
    """``bootstrap_timeouts``: the learner collects exactly what rejax's collects until an episode's last period.
    That period is stored with ``done`` false and the observation the episode truly reached (rejax stores ``done``
    true and the next episode's first observation); the row then starts a fresh episode, which it acts on next."""
    import jax

    from agents.training.jax_engine import timeout_aware

    plain, _ = _algo(name)
    aware, _ = _algo(name, timeout_aware(name))
    env, params = plain.env, plain.env_params
    n = env.core.n_steps
    a = p = plain.init_state(jax.random.PRNGKey(4))
    step_a, step_p = jax.jit(aware.collect_transitions), jax.jit(plain.collect_transitions)
    reached = jax.jit(jax.vmap(lambda s, u: env.step_env(None, s, u, params)[0]))
    for k in range(1, n + 3):
        before = a
        a, mb_a = step_a(a)
        p, mb_p = step_p(p)
        if k < n:  # the same transitions, to the bit: one computation
            for x, y in zip(mb_a, mb_p, strict=True):
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
            assert not np.any(np.asarray(mb_a.done))
        elif k == n:  # the time limit
            assert np.all(np.asarray(mb_p.done)) and not np.any(np.asarray(mb_a.done))
            np.testing.assert_array_equal(np.asarray(mb_a.obs), np.asarray(mb_p.obs))
            np.testing.assert_array_equal(np.asarray(mb_a.next_obs), np.asarray(reached(before.env_state, mb_a.action)))
            assert not np.array_equal(np.asarray(mb_a.next_obs), np.asarray(p.last_obs))  # not the reset's
            assert np.all(np.asarray(a.env_state.k) == 0)
            np.testing.assert_array_equal(np.asarray(a.last_obs), np.asarray(jax.vmap(env.get_obs)(a.env_state)))
        else:  # the next episode goes on from its first period
            assert np.all(np.asarray(a.env_state.k) == k - n) and not np.any(np.asarray(mb_a.done))
            np.testing.assert_array_equal(np.asarray(mb_a.obs), np.asarray(jax.vmap(env.get_obs)(before.env_state)))


def test_the_persistent_compilation_cache_serves_a_second_process(tmp_path) -> None:
    """JAX's compilation cache in the user's cache folder: the first process writes the compiled program, a
    second one loads it and writes nothing; HALFQUAD_JAX_CACHE=off turns it off."""
    import os
    import subprocess
    import sys

    code = (
        "from agents.training.jax_cache import compilation_cache\n"
        "p = compilation_cache()\n"
        "import jax, jax.numpy as jnp\n"
        "jax.jit(lambda x: jnp.sin(x) * 2.0 + jnp.cumsum(x))(jnp.ones(7)).block_until_ready()\n"
        "print('off' if p is None else len(list(p.iterdir())))\n"
    )
    env = {**os.environ, "HALFQUAD_HOME": str(tmp_path)}

    def run(**extra: str) -> str:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**env, **extra})
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    first = run()
    assert int(first) >= 1 and (tmp_path / "cache" / "jax").is_dir()
    assert run() == first  # served from the cache: nothing new written
    assert run(HALFQUAD_JAX_CACHE="off") == "off"
    # a cache folder that cannot be made: the run goes on without one, and says so in one line
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**env, "HALFQUAD_HOME": str(blocked)}
    )
    assert out.returncode == 0 and out.stdout.strip() == "off", out.stderr
    assert "no persistent compilation cache: cannot make" in out.stderr and "Traceback" not in out.stderr
