"""The policy's recent commands as part of its observation: an action history for plants with a rotor lag.

An Aero 2's rotors lag the voltage by about 0.16 s, 8 control periods at 50 Hz, so the
thrust now depends on the commands of the last 8 periods, and the task's observation
holds only the last (``prev_action``).  With ``K`` past commands appended, a policy sees
what its rotors are still answering to: frame stacking of the one entry that matters.

The task (``HalfQuadYaw-v1``) is unchanged.  Training wraps its vector env in
:class:`~agents.training.vec_adapter.ActionHistoryVecEnv` (SB3) or its gymnax env in
:func:`gymnax_with_history` (the JAX engine); a trained agent keeps the same history in SB3's ``state``
(:func:`augment`), so it is scored by the same protocol as every other policy, and
runs on the device unchanged.  All three go through :func:`augment`, one formula, on
numpy or on ``jax.numpy``.  This module needs neither SB3 nor torch, so the JAX engine
and a numpy ``.npz`` agent with a history run on an install without them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from halfquad_gym.task import OBS

__all__ = ["augment", "augmented_space", "gymnax_with_history", "MAX_HISTORY", "check_history"]

#: the longest history accepted, periods (2 s at 50 Hz)
MAX_HISTORY = 100


def augmented_space(space: spaces.Box, k: int) -> spaces.Box:
    """The observation space with ``k`` past normalised commands in ``[-1, 1]`` appended."""
    lo = np.concatenate([space.low, -np.ones(k, dtype=np.float32)]).astype(np.float32)
    hi = np.concatenate([space.high, np.ones(k, dtype=np.float32)]).astype(np.float32)
    return spaces.Box(lo, hi, dtype=np.float32)


def augment(obs: Any, history: Any, start: Any, xp: Any = np) -> tuple[Any, Any]:
    """The observation with its history, and the history for the next period.

    Parameters
    ----------
    obs : ndarray
        ``(n, 5)`` observations of the task; entry ``prev_action`` is the command of the
        last period.
    history : ndarray or None
        ``(n, K)``: the commands before that, newest first (None: all zero).
    start : ndarray
        ``(n,)`` bool: rows whose episode starts now; their history restarts at 0 (the
        plant starts at rest, with no command before).
    xp : module
        ``numpy`` (default) or ``jax.numpy`` (under ``jit``, in the JAX engine).

    Returns
    -------
    tuple
        ``(n, 5 + K)`` float32 observations, and the ``(n, K)`` history that goes with the
        next period's observation (this period's ``prev_action`` pushed in front).
    """
    o = xp.asarray(obs, dtype=xp.float32)
    h = xp.asarray(history, dtype=xp.float32)
    h = xp.where(xp.asarray(start, dtype=bool)[:, None], 0.0, h).astype(xp.float32)
    nxt = xp.concatenate([o[:, OBS["prev_action"] : OBS["prev_action"] + 1], h[:, :-1]], axis=1)
    return xp.concatenate([o, h], axis=1), nxt


def gymnax_with_history(env: Any, k: int) -> Any:
    """A gymnax environment (:func:`halfquad_gym.jax_env.gymnax_env`) whose observations carry the last ``k``
    commands before ``prev_action``, as :class:`~agents.training.vec_adapter.ActionHistoryVecEnv`'s do: for the JAX
    engine.

    Its state is ``(the task's state, the (k,) history)``; the history restarts at 0 at every
    reset, gymnax's automatic one included.  Needs ``gymnax`` (the ``jax-train`` extra).
    """
    check_history(k)
    import jax.numpy as jnp
    from gymnax.environments import environment
    from gymnax.environments import spaces as gymnax_spaces

    inner = env
    no_start = jnp.zeros(1, dtype=bool)

    class WithHistory(environment.Environment):
        """The task with its last ``k`` commands in the observation."""

        core = inner.core

        @property
        def default_params(self) -> Any:
            return inner.default_params

        def step_env(self, key: Any, state: Any, action: Any, params: Any) -> tuple:
            task, history = state
            # the history that goes with the next observation: this one's prev_action pushed in front
            _, nxt = augment(inner.get_obs(task, params)[None], history[None], no_start, jnp)
            obs, task, reward, done, info = inner.step_env(key, task, action, params)
            return jnp.concatenate([obs, nxt[0]]), (task, nxt[0]), reward, done, info

        def reset_env(self, key: Any, params: Any) -> tuple:
            obs, task = inner.reset_env(key, params)
            history = jnp.zeros(k, dtype=jnp.float32)
            return jnp.concatenate([obs, history]), (task, history)

        def get_obs(self, state: Any, params: Any = None, key: Any = None) -> Any:
            return jnp.concatenate([inner.get_obs(state[0], params), state[1]])

        def is_terminal(self, state: Any, params: Any) -> Any:
            return inner.is_terminal(state[0], params)

        @property
        def name(self) -> str:
            return inner.name

        @property
        def num_actions(self) -> int:
            return 1

        def action_space(self, params: Any = None) -> Any:
            return inner.action_space(params)

        def observation_space(self, params: Any = None) -> Any:
            space = inner.observation_space(params)
            high = jnp.concatenate([jnp.asarray(space.high, dtype=jnp.float32), jnp.ones(k, dtype=jnp.float32)])
            return gymnax_spaces.Box(-high, high, (high.shape[0],), jnp.float32)

    return WithHistory()


def check_history(k: Any) -> None:
    """An action history of 1 to :data:`MAX_HISTORY` periods; ``ValueError`` says so."""
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_HISTORY:
        raise ValueError(f"the action history must be 1 to {MAX_HISTORY} periods, got {k!r}")
