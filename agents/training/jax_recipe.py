"""The JAX engine's recipes: ``agents/hyperparams/jax.yml``, its checks, and what rejax's fields do not say.

A recipe is rejax's field names plus a few keys of the run (:data:`RUN_KEYS`).  This module
reads and checks one (every error names the key and what it takes), counts its steps
(:func:`chunk_steps`: rejax's iterations in a compiled chunk), turns rl-zoo3's ``lin_<value>``
into the schedule rejax's optimiser takes (:func:`learning_rate`), and starts PPO's actor
at a spread of its own (:func:`with_log_std`).  The engine itself is
:mod:`agents.training.jax_engine`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import yaml

from agents.training.algos import algorithm
from agents.training.config import HYPERPARAMS_DIR, LinearSchedule, schedules
from agents.training.grammar import apply_overrides

__all__ = [
    "JAX_HYPERPARAMS",
    "RUN_KEYS",
    "load_jax_hyperparams",
    "check_jax_hyperparams",
    "knob",
    "iteration_steps",
    "chunk_steps",
    "learning_rate",
    "with_log_std",
]

#: the JAX engine's recipes, one section per algorithm (rejax's field names)
JAX_HYPERPARAMS = HYPERPARAMS_DIR / "jax.yml"
#: keys of a recipe that are not rejax fields
#: (``average_steps``: the horizon, in environment steps, of the averaged actor that the evaluations, the
#: picked and the final models hold, as SB3's ``--average-steps``; 0 or absent: the weights as trained)
#: (``bootstrap_timeouts``: SAC and TD3 learn the time limit as a truncation, not a terminal state; see
#: :func:`~agents.training.jax_replay.timeout_aware`)
#: (``log_std_init``: PPO's first log standard deviation of its actions, as SB3's ``policy_kwargs``; rejax's is 0)
RUN_KEYS = {"n_timesteps", "eval_freq", "average_steps", "bootstrap_timeouts", "log_std_init"}


def load_jax_hyperparams(algo: str, overrides: list[str] | None = None) -> dict[str, Any]:
    """The recipe of ``algo`` from :data:`JAX_HYPERPARAMS`, with ``key=value`` overrides (read as SB3's are:
    :func:`~agents.training.grammar.apply_overrides`)."""
    algorithm(algo)  # names the valid ones
    data = yaml.safe_load(JAX_HYPERPARAMS.read_text())
    return apply_overrides(dict(data[algo]), overrides)


def _field_default(algo: str, name: str) -> Any:
    return next(f.default for f in dataclasses.fields(algorithm(algo).rejax_class()) if f.name == name)


def _rate(algo: str, hp: dict[str, Any]) -> Any:
    """The recipe's ``learning_rate`` (rejax's default where it has none), a ``lin_`` one as a LinearSchedule."""
    given = hp.get("learning_rate", _field_default(algo, "learning_rate"))
    if isinstance(given, str) and algo != "ppo":
        raise ValueError(
            f"learning_rate={given!r}: {algo} takes a number in the JAX engine (the lin_ schedule is for ppo), "
            "e.g. learning_rate=0.001"
        )
    return schedules({"learning_rate": given})["learning_rate"]  # names a bad lin_


def check_jax_hyperparams(algo: str, hp: dict[str, Any]) -> None:
    """Every key is a field of rejax's algorithm (or a run key): name the unknown ones and what is allowed."""
    for key in ("normalize_observations", "normalize_rewards"):
        if hp.get(key):
            raise ValueError(
                f"{key} cannot run in the JAX engine: rejax 0.1.3 keeps its running statistics in "
                "float32 and updates them in float64 under jax_enable_x64 (the physics' float64), which "
                "its scan refuses; remove it"
            )
    cls = algorithm(algo).rejax_class()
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
    rate = _rate(algo, hp)
    if isinstance(rate, LinearSchedule) and not (math.isfinite(rate.initial) and rate.initial > 0):
        raise ValueError(f"learning_rate={rate!r}: the rate to decay from must be a positive number, e.g. lin_0.001")


def knob(algo: str, hp: dict[str, Any], name: str) -> int:
    """A recipe's integer knob, or rejax's default for it."""
    if name in hp:
        return int(hp[name])
    default = _field_default(algo, name)
    if not isinstance(default, int):
        raise ValueError(f"rejax's {algo} has no integer default for {name!r}: give it in the recipe")
    return default


def iteration_steps(algo: str, hp: dict[str, Any]) -> int:
    """Environment steps of one rejax iteration: PPO's rollout, ``num_envs * num_steps``; SAC's ``num_envs``;
    TD3's ``num_envs * policy_delay`` (it collects a step before each of its critic updates)."""
    extra = algorithm(algo).rejax_iteration_knob
    return knob(algo, hp, "num_envs") * (knob(algo, hp, extra) if extra else 1)


def chunk_steps(algo: str, hp: dict[str, Any]) -> int:
    """Environment steps of one compiled chunk: ``eval_freq`` rounded up to whole iterations, as rejax's
    training loop rounds it."""
    per_iteration = iteration_steps(algo, hp)
    return -(-int(hp["eval_freq"]) // per_iteration) * per_iteration


def learning_rate(algo: str, hp: dict[str, Any]) -> Any:
    """The recipe's learning rate for rejax: its number, or for ``lin_<value>`` a schedule of the update count.

    ``lin_<value>`` is rl-zoo3's linear decay, read as SB3 reads it
    (:class:`~agents.training.config.LinearSchedule`, called with the share of the run still to
    go): ``value`` at the first update, falling by ``value / updates`` an update, so 0 from the
    end of the budget (``n_timesteps`` rounded up to whole chunks) on.  SB3 steps it once a
    rollout; here it steps at every update.  rejax hands the rate to ``optax.adam``, which calls it
    with each network's count of updates: PPO updates its actor and its critic
    ``num_epochs * num_minibatches`` times an iteration.
    """
    rate = _rate(algo, hp)
    if not isinstance(rate, LinearSchedule):
        return rate
    from halfquad_gym.backend_jax import jnp

    chunk = chunk_steps(algo, hp)
    iterations = -(-int(hp["n_timesteps"]) // chunk) * chunk // iteration_steps(algo, hp)
    updates = iterations * knob(algo, hp, "num_epochs") * knob(algo, hp, "num_minibatches")
    # exactly 0 from the budget on (optax's linear_schedule, init + (end - init) * frac, leaves about 1e-11)
    return lambda count: rate(jnp.clip(1.0 - count / updates, 0.0, 1.0))


def with_log_std(init: Any, log_std: float) -> Any:
    """``init`` (a key to a PPO training state) with the actor's ``action_log_std`` set to ``log_std``.

    Adam's moments start at 0 whatever the weights, so only the weights change; the averaged
    actor, where the recipe keeps one, starts from them."""
    from halfquad_gym.backend_jax import jnp

    def start(rng: Any) -> Any:
        ts = init(rng)
        params = ts.actor_ts.params
        inner = {**params["params"]}
        inner["action_log_std"] = jnp.full_like(inner["action_log_std"], log_std)
        return ts.replace(actor_ts=ts.actor_ts.replace(params={**params, "params": inner}))

    return start
