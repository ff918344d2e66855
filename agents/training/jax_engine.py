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

from agents.policies.agent import TrainedAgent
from agents.policies.mlp import MlpPolicy, save_mlp
from agents.training.algos import algorithm
from agents.training.config import TrainConfig
from agents.training.evaluations import EvaluationLog
from agents.training.jax_cache import CACHE_ENV, cache_entries, compilation_cache
from agents.training.jax_recipe import (
    RUN_KEYS,
    check_jax_hyperparams,
    chunk_steps,
    iteration_steps,
    learning_rate,
    with_log_std,
)
from agents.training.jax_replay import timeout_aware, uniform_replay
from agents.training.runs import keep_final_as_best, run_dir_for, score_run
from halfquad_gym import ENV_ID
from halfquad_gym.streams import episode_seed

__all__ = [
    "training_bank",
    "train_jax",
    "export_actor",
    "BANK_EPISODES",
    "actor_activation",
    "uniform_replay",
    "build_learner",
    "averaged_chunk",
    "timeout_aware",
    "Program",
    "compile_program",
]

#: episodes in the training bank, each reset picking one at random: about as many as one seed of the default
#: recipe plays (983 episodes of 1000 steps; drawn with replacement, a run meets about 60 % of them)
BANK_EPISODES = 1024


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
    cls = timeout_aware(cfg.algo) if hp.get("bootstrap_timeouts", False) else algorithm(cfg.algo).rejax_class()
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
    per_chunk = chunk_steps(base.algo, hp)
    init = (lambda rng: uniform_replay(algo.init_state(rng))) if algorithm(base.algo).off_policy else algo.init_state
    if "log_std_init" in hp:
        init = with_log_std(init, float(hp["log_std_init"]))
    ts = jax.jit(jax.vmap(init))(jnp.stack([jax.random.PRNGKey(s) for s in seeds]))
    horizon = int(hp.get("average_steps", 0))
    t_compile = time.time()
    if horizon:  # the carry is (training state, averaged actor), the average starting at the first weights
        per_iteration = iteration_steps(base.algo, hp)
        one = averaged_chunk(algo, per_chunk // per_iteration, math.exp(-per_iteration / horizon))
        ts = (ts, ts.actor_ts.params)
        chunk = jax.jit(jax.vmap(one)).lower(ts).compile()
    else:
        chunk = jax.jit(jax.vmap(lambda ts: algo.train(train_state=ts)[0])).lower(ts).compile()
    return Program(chunk, ts, per_chunk, horizon, time.time() - t_compile)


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
    per_chunk = chunk_steps(base.algo, hp)
    n_chunks = -(-int(hp["n_timesteps"]) // per_chunk)
    if per_chunk != hp["eval_freq"] or n_chunks * per_chunk != hp["n_timesteps"]:
        print(
            f"note: a chunk is a whole number of {base.algo} iterations: {per_chunk} steps (eval_freq "
            f"{hp['eval_freq']}), so the run trains {n_chunks * per_chunk} steps",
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
            timesteps=n_chunks * per_chunk,
            eval_freq=per_chunk,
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
        f"{n_chunks} chunks of {per_chunk} steps -> {dirs[0].parent}",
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
