"""halfquad_gym: the Quanser Aero half-quadrotor as a Gymnasium environment.

``import halfquad_gym`` registers ``HalfQuadYaw-v1`` (and ``HalfQuadYawHardware-v1``, the
same task on a real Aero, :mod:`halfquad_gym.hardware`); ``gym.make("halfquad_gym:HalfQuadYaw-v1")``
works without the import.  Under Gymnasium's version rule a name stands for one task, so
0.1.0's ``HalfQuadYaw-v0`` and ``HalfQuadYawHardware-v0``, whose task is gone (see the
env's Version History), are not registered: ``gym.make("HalfQuadYaw-v0")`` raises
Gymnasium's own ``DeprecatedEnv``, naming ``HalfQuadYaw-v1``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from . import model
from .params import PROFILES, AeroParams

__version__ = "0.3.0.dev0"  # PEP 440; pyproject.toml reads it from here
__all__ = ["AeroParams", "PROFILES", "model", "register_envs", "ENV_ID", "HARDWARE_ENV_ID", "__version__"]

ENV_ID = "HalfQuadYaw-v1"
HARDWARE_ENV_ID = "HalfQuadYawHardware-v1"


def register_envs() -> None:
    """Register ``HalfQuadYaw-v1`` and ``HalfQuadYawHardware-v1`` with Gymnasium (idempotent)."""
    if ENV_ID not in registry:
        # No registered max_episode_steps: the env truncates itself after episode_seconds,
        # whatever dt is (a fixed TimeLimit would cut 60 s episodes at 20 s, or 10 s ones at
        # dt = 0.01).  A max_episode_steps given to gym.make still adds a TimeLimit.
        register(
            id=ENV_ID,
            entry_point="halfquad_gym.env:HalfQuadYawEnv",
            vector_entry_point="halfquad_gym.vector:HalfQuadYawVectorEnv",
        )
    if HARDWARE_ENV_ID not in registry:
        # a real device: never deterministic, and no vector version
        register(id=HARDWARE_ENV_ID, entry_point="halfquad_gym.hardware:HalfQuadYawHardwareEnv", nondeterministic=True)


register_envs()
