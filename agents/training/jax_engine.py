"""Training under ``jit``: ``halfquad train --engine jax`` (rejax's PPO, SAC and TD3 on the JAX environment).

Reads top to bottom:

1. the training episodes are drawn into an :class:`~halfquad_gym.jax_env.EpisodeBank`
   (the same episodes the numpy environments run for those seeds), and the task on it
   is a gymnax environment (:func:`~halfquad_gym.jax_env.gymnax_env`);
2. rejax's algorithm is built from the recipe (``agents/hyperparams/jax.yml``, with
   ``--set`` overrides) and its training state is initialised for every seed at once
   (``jax.vmap``);
3. training runs as compiled chunks of ``eval_freq`` environment steps, all seeds in
   one call.  Between chunks the host holds each seed's policy: it is exported to
   numpy (:class:`~agents.policies.mlp.MlpPolicy`) and scored with the numpy protocol and
   the validation suite while the next chunk runs, so ``best_model.npz`` is chosen on
   validation as for SB3, and Ctrl-C keeps the last chunk's model;
4. each seed gets a run directory laid out as SB3's (``config.yaml``,
   ``evaluations.json``, ``model.npz``, ``best_model.npz``, the scorecards and the
   step-response plot), so ``halfquad eval``, ``compare``, ``report`` and
   ``run --hardware`` take it, without JAX.

Needs the ``jax-train`` extra (``pip install "halfquad_gym[jax-train]"``).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from agents.policies.agent import TrainedAgent
from agents.policies.mlp import MlpPolicy, save_mlp
from agents.training.algos import algorithm
from agents.training.config import HYPERPARAMS_DIR, LinearSchedule, TrainConfig, schedules
from agents.training.evaluations import EvaluationLog
from agents.training.grammar import apply_overrides
from agents.training.jax_cache import CACHE_ENV, cache_entries, compilation_cache
from agents.training.jax_replay import timeout_aware, uniform_replay
from agents.training.runs import keep_final_as_best, run_dir_for, score_run
from halfquad_gym import ENV_ID
from halfquad_gym.streams import episode_seed

__all__ = [
    "JAX_HYPERPARAMS",
    "load_jax_hyperparams",
    "training_bank",
    "train_jax",
    "export_actor",
    "BANK_EPISODES",
    "actor_activation",
    "check_jax_hyperparams",
    "uniform_replay",
    "build_learner",
    "averaged_chunk",
    "timeout_aware",
    "RUN_KEYS",
    "Program",
    "compile_program",
    "learning_rate",
]

#: the JAX engine's recipes, one section per algorithm (rejax's field names)
JAX_HYPERPARAMS = HYPERPARAMS_DIR / "jax.yml"
#: episodes in the training bank, each reset picking one at random: about as many as one seed of the default
#: recipe plays (983 episodes of 1000 steps; drawn with replacement, a run meets about 60 % of them)
BANK_EPISODES = 1024
#: keys of a recipe that are not rejax fields
#: (``average_steps``: the horizon, in environment steps, of the averaged actor that the evaluations, the
#: picked and the final models hold, as SB3's ``--average-steps``; 0 or absent: the weights as trained)
#: (``bootstrap_timeouts``: SAC and TD3 learn the time limit as a truncation, not a terminal state; see
#: :func:`timeout_aware`)
#: (``log_std_init``: PPO's first log standard deviation of its actions, as SB3's ``policy_kwargs``; rejax's is 0)
RUN_KEYS = {"n_timesteps", "eval_freq", "average_steps", "bootstrap_timeouts", "log_std_init"}


def load_jax_hyperparams(algo: str, overrides: list[str] | None = None) -> dict[str, Any]:
    """The recipe of ``algo`` from :data:`JAX_HYPERPARAMS`, with ``key=value`` overrides (read as SB3's are:
    :func:`~agents.training.grammar.apply_overrides`)."""
    algorithm(algo)  # names the valid ones
    data = yaml.safe_load(JAX_HYPERPARAMS.read_text())
    return apply_overrides(dict(data[algo]), overrides)


def _algo_class(algo: str) -> Any:
    return algorithm(algo).rejax_class()


def check_jax_hyperparams(algo: str, hp: dict[str, Any]) -> None:
    """Every key is a field of rejax's algorithm (or a run key): name the unknown ones and what is allowed."""
    import dataclasses

    for key in ("normalize_observations", "normalize_rewards"):
        if hp.get(key):
            raise ValueError(
                f"{key} cannot run in the JAX engine: rejax 0.1.3 keeps its running statistics in "
                "float32 and updates them in float64 under jax_enable_x64 (the physics' float64), which "
                "its scan refuses; remove it"
            )
    cls = _algo_class(algo)
    fields = {f.name for f in dataclasses.fields(cls)} - {"env", "env_params", "eval_callback", "actor", "critic"}
    allowed = fields | RUN_KEYS | {"agent_kwargs", "actor_kwargs", "critic_kwargs", "hidden_layer_sizes"}
    unknown = sorted(set(hp) - allowed)
    if unknown:
        raise ValueError(f"unknown {algo} hyperparameter(s) {unknown} for the JAX engine; allowed: {sorted(allowed)}")
    for k in ("n_timesteps", "eval_freq"):
        v = hp.get(k)
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError(f"{k} must be a positive integer number of environment steps, got {v!r}")
    v = hp.get("average_steps", 0)
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"average_steps must be a whole number of environment steps, 0 (off) or more, got {v!r}")
    if "bootstrap_timeouts" in hp:
        if not algorithm(algo).off_policy:
            raise ValueError(
                "bootstrap_timeouts is for the replay learners (sac, td3); rejax's PPO ends its "
                "advantages at every episode's end"
            )
        if not isinstance(hp["bootstrap_timeouts"], bool):
            raise ValueError(f"bootstrap_timeouts is true or false, got {hp['bootstrap_timeouts']!r}")
    if "log_std_init" in hp:
        v = hp["log_std_init"]
        if algo != "ppo":
            raise ValueError(f"log_std_init is for ppo's Gaussian actor; {algo}'s has no such start, remove it")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not -5 <= v <= 1:
            raise ValueError(f"log_std_init is a number in [-5, 1] (rejax's start is 0), got {v!r}")
    rate = schedules({"learning_rate": hp.get("learning_rate", 0.0003)})["learning_rate"]  # names a bad lin_
    if isinstance(rate, LinearSchedule):
        if algo != "ppo":
            raise ValueError(
                f"learning_rate={rate!r}: the JAX engine's lin_ schedule is for ppo only; give {algo} a "
                f"number, e.g. learning_rate=0.001"
            )
        if not rate.initial > 0:
            raise ValueError(f"learning_rate={rate!r}: the rate to decay from must be positive")


def learning_rate(algo: str, hp: dict[str, Any]) -> Any:
    """The recipe's learning rate for rejax: its number, or for ``lin_<value>`` a schedule of the update count.

    ``lin_<value>`` is rl-zoo3's linear decay, as SB3 reads it (:class:`~agents.training.config.LinearSchedule`):
    from ``value`` at the first update to 0 after the run's budget, ``n_timesteps`` rounded up to whole
    chunks.  rejax hands the rate to ``optax.adam``, which calls it with each network's count of updates:
    PPO updates its actor and its critic ``num_epochs * num_minibatches`` times per iteration.
    """
    rate = schedules({"learning_rate": hp.get("learning_rate", 0.0003)})["learning_rate"]
    if not isinstance(rate, LinearSchedule):
        return rate
    from halfquad_gym.backend_jax import jnp

    chunk = _chunk_steps(algo, hp)
    iterations = -(-int(hp["n_timesteps"]) // chunk) * chunk // _iteration_steps(algo, hp)
    updates = iterations * _knob(algo, hp, "num_epochs") * _knob(algo, hp, "num_minibatches")
    initial = rate.initial
    # SB3's form, the rate times the share still to go: exactly 0 from the budget on (optax's leaves about 1e-11)
    return lambda count: initial * jnp.clip(1.0 - count / updates, 0.0, 1.0)


# --------------------------------------------------------------------------- export
def export_actor(algo: str, params: Any, dt: float, activation: str, obs_rms: Any = None) -> MlpPolicy:
    """A trained rejax actor as a numpy :class:`MlpPolicy` (deterministic: the mean, or its tanh).

    ``obs_rms`` (rejax's observation statistics, where the run normalised them) is folded
    into the first layer: ``W (x - m) / s + b = (W / s) x + (b - W m / s)``.
    """
    p = params["params"]
    actor = algorithm(algo).actor
    if actor == "deterministic":  # DeterministicPolicy: Dense_0 .. Dense_n, tanh on the last
        names = sorted(p, key=lambda k: int(k.split("_")[1]))
        layers = [p[k] for k in names]
        log_std = np.zeros(layers[-1]["bias"].shape)
    else:  # Gaussian (PPO) or squashed Gaussian (SAC): an MLP of features, then the mean
        feats = p["features"]
        layers = [feats[k] for k in sorted(feats, key=lambda k: int(k.split("_")[1]))] + [p["action_mean"]]
        log_std = np.asarray(p["action_log_std"]) if actor == "gaussian" else np.zeros(layers[-1]["bias"].shape)
    weights = [np.asarray(x["kernel"], dtype=np.float64) for x in layers]
    biases = [np.asarray(x["bias"], dtype=np.float64) for x in layers]
    if obs_rms is not None:
        m = np.asarray(obs_rms.mean, dtype=np.float64)
        s = np.sqrt(np.asarray(obs_rms.var, dtype=np.float64) + 1e-8)
        biases[0] = biases[0] - (m / s) @ weights[0]
        weights[0] = weights[0] / s[:, None]
    return MlpPolicy(weights, biases, activation, log_std, dt, squash=actor != "gaussian")


def actor_activation(algo: str, hp: dict[str, Any]) -> str:
    """The actor's hidden activation in a recipe (rejax's defaults: swish for PPO and TD3, relu for SAC)."""
    a = algorithm(algo)
    return str(hp.get(a.rejax_actor_kwargs, {}).get("activation", a.rejax_activation))


# --------------------------------------------------------------------------- the run
def training_bank(cfg: TrainConfig) -> Any:
    """The :class:`~halfquad_gym.jax_env.EpisodeBank` that training on ``cfg``'s task draws its episodes from
    (:data:`BANK_EPISODES`, keyed by the profile; the same for every seed and learner)."""
    from halfquad_gym.jax_env import EpisodeBank

    seeds = [episode_seed(0, "jax-train", cfg.profile, i) for i in range(BANK_EPISODES)]
    return EpisodeBank.draw(
        seeds,
        profile=cfg.profile,
        dt=cfg.dt,
        schedule=cfg.schedule,
        disturbance=cfg.disturbance,
        reward_weights=cfg.reward_weights,
    )


def build_learner(cfg: TrainConfig, hp: dict[str, Any]) -> Any:
    """rejax's algorithm on the training bank, training ``eval_freq`` steps per call."""
    from halfquad_gym.jax_env import gymnax_env

    env = gymnax_env(training_bank(cfg), algorithm(cfg.algo).rejax_action_dtype)
    if cfg.action_history:  # the last commands in the observation, as SB3's ActionHistoryVecEnv
        from agents.policies.action_history import gymnax_with_history

        env = gymnax_with_history(env, cfg.action_history)
    model = {k: v for k, v in hp.items() if k not in RUN_KEYS}
    if "learning_rate" in model:
        model["learning_rate"] = learning_rate(cfg.algo, hp)
    for k in ("agent_kwargs", "actor_kwargs", "critic_kwargs"):
        if k in model:
            model[k] = dict(model[k])
            if "hidden_layer_sizes" in model[k]:
                model[k]["hidden_layer_sizes"] = tuple(model[k]["hidden_layer_sizes"])
    # rejax's TD3 builds 64 x 64 networks whatever it is given: a recipe's hidden_layer_sizes replaces both
    fixed = algorithm(cfg.algo).rejax_fixed_sizes
    sizes = tuple(model.pop("hidden_layer_sizes")) if fixed and "hidden_layer_sizes" in model else None
    cls = timeout_aware(cfg.algo) if hp.get("bootstrap_timeouts", False) else _algo_class(cfg.algo)
    algo = cls.create(
        env=env,
        env_params=env.default_params,
        total_timesteps=hp["eval_freq"],
        eval_freq=hp["eval_freq"],
        skip_initial_evaluation=True,
        **model,
    )
    if sizes is not None:
        algo = algo.replace(
            actor=algo.actor.clone(hidden_layer_sizes=sizes), critic=algo.critic.clone(hidden_layer_sizes=sizes)
        )
    # the host scores the policies between calls: nothing to evaluate inside
    return algo.replace(eval_callback=lambda algo, ts, rng: ())


def _knob(algo: str, hp: dict[str, Any], name: str) -> int:
    """A recipe's integer knob, or rejax's default for it."""
    import dataclasses

    if name in hp:
        return int(hp[name])
    default = next(f.default for f in dataclasses.fields(_algo_class(algo)) if f.name == name)
    if not isinstance(default, int):
        raise ValueError(f"rejax's {algo} has no integer default for {name!r}: give it in the recipe")
    return default


def _iteration_steps(algo: str, hp: dict[str, Any]) -> int:
    """Environment steps of one rejax iteration: PPO's rollout, ``num_envs * num_steps``; SAC's ``num_envs``;
    TD3's ``num_envs * policy_delay`` (it collects a step before each of its critic updates)."""
    extra = algorithm(algo).rejax_iteration_knob
    return _knob(algo, hp, "num_envs") * (_knob(algo, hp, extra) if extra else 1)


def _chunk_steps(algo: str, hp: dict[str, Any]) -> int:
    """Environment steps of one compiled chunk: ``eval_freq`` rounded up to whole iterations, as rejax's
    training loop rounds it."""
    per_iteration = _iteration_steps(algo, hp)
    return -(-int(hp["eval_freq"]) // per_iteration) * per_iteration


def averaged_chunk(algo: Any, iterations: int, keep: float) -> Any:
    """One chunk of ``iterations`` rejax iterations that also keeps an exponential moving average of the actor.

    The function maps ``(train_state, average)`` to the same pair: after each iteration the
    average takes in the actor's weights with ``1 - keep``, as SB3's
    :class:`~agents.training.saving.PolicyAverage` does after each vector step (``keep =
    exp(-steps / horizon)`` for an iteration's environment steps).
    """
    import jax

    def step(_: Any, carry: tuple[Any, Any]) -> tuple[Any, Any]:
        ts, average = algo.train_iteration(carry[0]), carry[1]
        return ts, jax.tree.map(lambda a, p: keep * a + (1.0 - keep) * p, average, ts.actor_ts.params)

    return lambda carry: jax.lax.fori_loop(0, iterations, step, carry)


def _with_log_std(init: Any, log_std: float) -> Any:
    """``init`` with the actor's ``action_log_std`` set to ``log_std`` (PPO's Gaussian; Adam's moments start at 0
    whatever the weights, so only the weights change)."""
    from halfquad_gym.backend_jax import jnp

    def start(rng: Any) -> Any:
        ts = init(rng)
        params = ts.actor_ts.params
        inner = {**params["params"]}
        inner["action_log_std"] = jnp.full_like(inner["action_log_std"], log_std)
        return ts.replace(actor_ts=ts.actor_ts.replace(params={**params, "params": inner}))

    return start


class Program(NamedTuple):
    """A recipe's compiled chunk for a batch of seeds (:func:`compile_program`)."""

    #: the compiled chunk: the carry before ``chunk_steps`` environment steps of every seed to the one after
    chunk: Any
    #: the first carry: the training state of every seed (with its averaged actor where ``horizon``)
    carry: Any
    chunk_steps: int
    #: ``average_steps``: the horizon of the averaged actor, environment steps; 0: none
    horizon: int
    #: seconds spent compiling the chunk (or reading it from the persistent cache)
    compile_s: float


def compile_program(base: TrainConfig, hp: dict[str, Any], seeds: list[int]) -> Program:
    """Build rejax's learner for ``base``'s task and recipe ``hp``, initialise every seed of ``seeds`` at once,
    and compile one chunk for them all."""
    from halfquad_gym.backend_jax import jax, jnp

    algo = build_learner(base, hp)
    chunk_steps = _chunk_steps(base.algo, hp)
    init = (lambda rng: uniform_replay(algo.init_state(rng))) if algorithm(base.algo).off_policy else algo.init_state
    if "log_std_init" in hp:
        init = _with_log_std(init, float(hp["log_std_init"]))
    ts = jax.jit(jax.vmap(init))(jnp.stack([jax.random.PRNGKey(s) for s in seeds]))
    horizon = int(hp.get("average_steps", 0))
    t_compile = time.time()
    if horizon:  # the carry is (training state, averaged actor), the average starting at the first weights
        per_iteration = _iteration_steps(base.algo, hp)
        one = averaged_chunk(algo, chunk_steps // per_iteration, math.exp(-per_iteration / horizon))
        ts = (ts, ts.actor_ts.params)
        chunk = jax.jit(jax.vmap(one)).lower(ts).compile()
    else:
        chunk = jax.jit(jax.vmap(lambda ts: algo.train(train_state=ts)[0])).lower(ts).compile()
    return Program(chunk, ts, chunk_steps, horizon, time.time() - t_compile)


def train_jax(base: TrainConfig, seeds: list[int], baselines: bool = True) -> list[Path]:
    """Train ``base.algo`` for every seed of ``seeds`` in one compiled program; returns the run directories.

    Ctrl-C between chunks keeps each seed's last model (``model.npz``) and its
    evaluations, and re-raises.  A JAX run has no ``--resume``: its training state lives
    in the compiled program.
    """
    t_start = time.time()
    from halfquad_gym.backend_jax import jax

    cache = compilation_cache()
    cached_before = cache_entries(cache)

    hp = dict(base.hyperparams)
    check_jax_hyperparams(base.algo, hp)
    if base.init:
        raise ValueError("--init starts from an SB3 agent's weights: it is for --engine sb3")
    chunk_steps = _chunk_steps(base.algo, hp)
    n_chunks = -(-int(hp["n_timesteps"]) // chunk_steps)
    if chunk_steps != hp["eval_freq"] or n_chunks * chunk_steps != hp["n_timesteps"]:
        print(
            f"note: a chunk is a whole number of {base.algo} iterations: {chunk_steps} steps (eval_freq "
            f"{hp['eval_freq']}), so the run trains {n_chunks * chunk_steps} steps",
            file=sys.stderr,
        )
    program = compile_program(base, hp, seeds)
    chunk, ts, horizon, compile_s = program.chunk, program.carry, program.horizon, program.compile_s
    new_entries = cache_entries(cache) - cached_before
    if cache is None:
        where = f"no persistent cache (${CACHE_ENV})"
    elif new_entries:
        where = f"{new_entries} new entries in the cache {cache}"
    else:
        where = f"from the cache {cache}"
    print(f"compiled in {compile_s:.1f} s, {where} ({time.time() - t_start:.1f} s since the start)", file=sys.stderr)
    # the run directories only once the program exists: a recipe that cannot compile leaves nothing behind
    stamp = time.strftime("%Y%m%d-%H%M%S")
    cfgs = [
        replace(
            base,
            seed=s,
            engine="jax",
            average_steps=horizon,
            n_envs=int(hp.get("num_envs", 1)),
            timesteps=n_chunks * chunk_steps,
            eval_freq=chunk_steps,
        )
        for s in seeds
    ]
    dirs = [run_dir_for(c, stamp) for c in cfgs]
    for c, d in zip(cfgs, dirs, strict=True):
        c.run_dir = str(d)
        d.mkdir(parents=True, exist_ok=False)
        c.save(d / "config.yaml")
    print(
        f"training {base.algo} on {ENV_ID} ({base.profile}) with JAX: seeds {seeds} in one compiled program, "
        f"{n_chunks} chunks of {chunk_steps} steps -> {dirs[0].parent}",
        file=sys.stderr,
    )
    logs = [EvaluationLog(c, d, t_start, prefix=f"seed {c.seed} ") for c, d in zip(cfgs, dirs, strict=True)]
    last: list[MlpPolicy | None] = [None] * len(seeds)
    pending = chunk(ts)  # dispatched: runs while the host scores the chunk before it
    try:
        for i in range(n_chunks):
            done = pending
            state = done[0] if horizon else done
            steps = int(np.asarray(jax.device_get(state.global_step))[0])
            # the next chunk runs while the host scores this one, unless this evaluation may stop every seed still
            # training (each one short of its stop by this one): then it is dispatched only if one goes on
            last_call = all(log.may_stop_next for log in logs)
            if i + 1 < n_chunks and not last_call:
                pending = chunk(done)
            actors = jax.device_get(done[1] if horizon else state.actor_ts.params)  # what the run hands back
            for j, (cfg, log) in enumerate(zip(cfgs, logs, strict=True)):
                if log.stopped:  # stopped at spec: its final model is kept, the chunks after it are not its
                    continue
                pick = jax.tree_util.tree_map(lambda x, j=j: x[j], actors)
                last[j] = policy = export_actor(cfg.algo, pick, cfg.dt, actor_activation(cfg.algo, hp))
                _, better = log.evaluate(TrainedAgent(policy, cfg.dt, cfg), steps)  # its history, as when loaded
                if better:
                    save_mlp(policy, dirs[j] / "best_model.npz")
            if all(log.stopped for log in logs):
                break
            if i + 1 < n_chunks and last_call:
                pending = chunk(done)
    except KeyboardInterrupt:
        for d, kept in zip(dirs, last, strict=True):
            if kept is not None:
                save_mlp(kept, d / "model.npz")
        print(f"\ninterrupted; saved each seed's last model and evaluations in {dirs[0].parent}", file=sys.stderr)
        raise
    wall = time.time() - t_start
    for cfg, d, final, log in zip(cfgs, dirs, last, logs, strict=True):
        assert final is not None  # n_chunks >= 1
        save_mlp(final, d / "model.npz")
        keep_final_as_best(d)
        cfg.wall_s = log.history[-1]["wall_s"] if log.stopped else wall  # a stopped seed's training ended there
        cfg.save(d / "config.yaml")
    print(
        f"trained {len(seeds)} seed(s) in {wall:.1f} s: {compile_s:.1f} s compiling the chunk, "
        f"{wall - compile_s:.1f} s the rest (the bank, training, evaluations)",
        file=sys.stderr,
    )
    for cfg, d in zip(cfgs, dirs, strict=True):
        score_run(d, cfg, baselines)
    return dirs
