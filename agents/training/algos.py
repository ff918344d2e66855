"""The algorithms that ``halfquad train`` trains, with their facts, one table for both engines."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = ["Algorithm", "ALGORITHMS", "ALGOS", "algorithm"]


@dataclass(frozen=True)
class Algorithm:
    """One algorithm: its name, its classes in SB3 and in rejax, and what kind of learner it is.

    Everything the engines do differently per algorithm is a field here, so that a new
    algorithm is a new row of :data:`ALGORITHMS` (and its recipes in ``agents/hyperparams/``).
    """

    name: str
    #: the Stable-Baselines3 class (``stable_baselines3.<sb3>``)
    sb3: str
    #: the rejax class (``rejax.<rejax>``), for the JAX engine
    rejax: str
    #: learns from a replay buffer (saved beside the model, resumed with it; its time limit can be a truncation)
    off_policy: bool
    #: its actor: "gaussian" (a mean and a learned log std), "squashed" (tanh of a Gaussian) or "deterministic"
    actor: str
    #: takes SB3 action noise from the recipe's ``noise_type: normal`` and ``noise_std``
    action_noise: bool = False
    #: rejax: the recipe's key of the actor's network settings, and the actor's activation by default
    rejax_actor_kwargs: str = "agent_kwargs"
    rejax_activation: str = "swish"
    #: rejax: the knob besides ``num_envs`` whose product is the steps of one training iteration
    rejax_iteration_knob: str | None = None
    #: rejax builds 64 x 64 networks whatever its kwargs say: a recipe's ``hidden_layer_sizes`` replaces both
    rejax_fixed_sizes: bool = False
    #: the action dtype of its gymnax env: rejax 0.1.3's TD3 adds its exploration noise in float64 under
    #: jax_enable_x64 (which the physics needs) and picks between noisy and uniformly sampled actions with a
    #: lax.cond, which wants one dtype: so its action space is float64 (its networks stay float32)
    rejax_action_dtype: str = "float32"

    def sb3_class(self) -> Any:
        """The SB3 class (imports SB3 on first use)."""
        return getattr(importlib.import_module("stable_baselines3"), self.sb3)

    def rejax_class(self) -> Any:
        """The rejax class (imports rejax on first use: the jax-train extra)."""
        from halfquad_gym.extras import renderer_imports_deferred

        with renderer_imports_deferred():  # rejax imports gymnax, whose Pong imports seaborn
            module = importlib.import_module("rejax")
        return getattr(module, self.rejax)


ALGORITHMS = {
    "sac": Algorithm("sac", "SAC", "SAC", off_policy=True, actor="squashed", rejax_activation="relu"),
    "td3": Algorithm(
        "td3",
        "TD3",
        "TD3",
        off_policy=True,
        actor="deterministic",
        action_noise=True,
        rejax_actor_kwargs="actor_kwargs",
        rejax_iteration_knob="policy_delay",
        rejax_fixed_sizes=True,
        rejax_action_dtype="float64",
    ),
    "ppo": Algorithm("ppo", "PPO", "PPO", off_policy=False, actor="gaussian", rejax_iteration_knob="num_steps"),
}
ALGOS = tuple(ALGORITHMS)


def algorithm(name: str) -> Algorithm:
    """The table's entry for ``name``; ``ValueError`` names the valid ones."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; valid: {list(ALGOS)}") from None
