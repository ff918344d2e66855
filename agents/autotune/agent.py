"""How the loop gets its agent for the identified Aero: which engine, which algorithm, and which start."""

from __future__ import annotations

from typing import Any

__all__ = ["training_plan", "AERO2_LAG"]

#: a lag from which an Aero is an Aero 2 (its 0.16 s; an Aero 1 has none): the nearer shipped agent
AERO2_LAG = 0.08


def training_plan(params: Any, engine: str = "auto") -> dict[str, Any]:
    """How the loop trains its agent on an identified plant: the engine, the algorithm and the start.

    The start is the shipped agent of the nearer Aero (``pretrained-aero2`` where the
    identified rotor lag is at least :data:`AERO2_LAG`, else ``pretrained``), fine-tuned
    with SB3 (``--init``) until the stop at spec: the JAX engine cannot start from an SB3
    agent, and has no tuned recipe for a lagged Aero.  ``engine="jax"`` trains from scratch
    with the JAX engine's recipe instead (an Aero 1 only), where its extra is installed.
    """
    aero2 = float(params.thrust_lag) >= AERO2_LAG
    if engine not in ("auto", "sb3", "jax"):
        raise ValueError(f"unknown engine {engine!r}; allowed: ['auto', 'jax', 'sb3']")
    if engine == "jax":
        if aero2:
            raise ValueError(
                f"--engine jax has no recipe for an Aero with a {params.thrust_lag:.3g} s rotor lag; "
                "use --engine sb3 (or auto), which starts from the shipped Aero 2 agent"
            )
        return {"engine": "jax", "algo": "ppo", "init": None, "nearer": "lab"}
    init = "pretrained-aero2" if aero2 else "pretrained"
    return {"engine": "sb3", "algo": "ppo" if aero2 else "sac", "init": init, "nearer": "aero2" if aero2 else "lab"}
