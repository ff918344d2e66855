"""The algorithms that ``halfquad train`` trains, with their facts, one table for both engines."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = ["Algorithm", "ALGORITHMS", "ALGOS", "algorithm"]


@dataclass(frozen=True)
class Algorithm:
    """One algorithm: its name, its classes in SB3 and in rejax, and what kind of learner it is."""

    name: str
    #: the Stable-Baselines3 class (``stable_baselines3.<sb3>``)
    sb3: str
    #: the rejax class (``rejax.<rejax>``), for the JAX engine
    rejax: str
    #: learns from a replay buffer (saved beside the model, resumed with it; its time limit can be a truncation)
    off_policy: bool

    def sb3_class(self) -> Any:
        """The SB3 class (imports SB3 on first use)."""
        return getattr(importlib.import_module("stable_baselines3"), self.sb3)

    def rejax_class(self) -> Any:
        """The rejax class (imports rejax on first use: the jax-train extra)."""
        return getattr(importlib.import_module("rejax"), self.rejax)


ALGORITHMS = {
    "sac": Algorithm("sac", "SAC", "SAC", off_policy=True),
    "td3": Algorithm("td3", "TD3", "TD3", off_policy=True),
    "ppo": Algorithm("ppo", "PPO", "PPO", off_policy=False),
}
ALGOS = tuple(ALGORITHMS)


def algorithm(name: str) -> Algorithm:
    """The table's entry for ``name``; ``ValueError`` names the valid ones."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; valid: {list(ALGOS)}") from None
