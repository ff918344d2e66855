"""The JAX engine's replay learners as SB3 runs them: the time limit stored as a truncation, and uniform sampling.

:func:`timeout_aware` (the recipe's ``bootstrap_timeouts``) and :func:`uniform_replay` (every
off-policy run) adapt rejax's SAC and TD3; :mod:`agents.training.jax_engine` builds its
learners with them.  Needs the ``jax-train`` extra.
"""

from __future__ import annotations

import functools
from typing import Any

from agents.training.algos import algorithm

__all__ = ["timeout_aware", "uniform_replay"]


@functools.cache
def timeout_aware(algo: str) -> Any:
    """rejax's SAC or TD3, storing the time limit as SB3's replay buffer does (``handle_timeout_termination``).

    rejax stores gymnax's ``done`` as a terminal state, so its critic's target at an episode's
    last period is the reward alone (``r + gamma (1 - done) Q'``), and gymnax's automatic reset
    hands it the next episode's first observation as ``next_obs``.  The task has no terminal
    state: an episode ends only at its time limit.  This learner steps without the automatic
    reset, stores the last period with ``done`` false and the observation it truly reached, so
    the target bootstraps through the limit, and then resets the rows whose episode ended
    before the next period is acted on.  Before the limit it collects exactly what rejax's
    own learner collects (its random stream is rejax's; the resets draw from a key folded
    off it).
    """
    if not algorithm(algo).off_policy:
        raise ValueError(f"timeout_aware takes a replay learner (sac or td3), got {algo!r}")
    import jax
    import jax.numpy as jnp

    base = algorithm(algo).rejax_class()

    class TimeoutAware(base):  # type: ignore[misc, valid-type]
        @property
        def vmap_step(self) -> Any:
            return jax.vmap(self.env.step_env, in_axes=(0, 0, 0, None))  # no automatic reset

        def collect_transitions(self, ts: Any, *args: Any, **kwargs: Any) -> Any:  # TD3's takes uniform=
            ts, mb = super().collect_transitions(ts, *args, **kwargs)
            # the resets' key folded from the state's, which goes on as rejax's own
            keys = jax.random.split(jax.random.fold_in(ts.rng, 1), self.num_envs)
            obs, state = self.vmap_reset(keys, self.env_params)

            def pick(fresh: Any, old: Any) -> Any:
                return jnp.where(jnp.reshape(mb.done, mb.done.shape + (1,) * (fresh.ndim - 1)), fresh, old)

            ts = ts.replace(last_obs=pick(obs, ts.last_obs), env_state=jax.tree.map(pick, state, ts.env_state))
            return ts, mb._replace(done=jnp.zeros_like(mb.done))

    TimeoutAware.__name__ = TimeoutAware.__qualname__ = f"TimeoutAware{base.__name__}"
    return TimeoutAware


@functools.cache
def _uniform_replay_buffer() -> type:
    import jax
    from rejax.buffers import ReplayBuffer

    class UniformReplayBuffer(ReplayBuffer):
        """rejax's replay buffer, sampling as SB3's: indices uniform over the entries, with replacement."""

        def sample(self, num: int, rng: Any) -> Any:
            index = jax.random.randint(rng, (num,), 0, self.num_entries)
            return jax.tree.map(lambda arr: arr[index], self.data)

    return UniformReplayBuffer


def uniform_replay(train_state: Any) -> Any:
    """``train_state`` with SB3's replay sampling: each minibatch drawn uniformly, with replacement.

    rejax 0.1.3's ``ReplayBuffer.sample`` draws without replacement over the whole buffer
    (``jax.random.choice`` with weights), at a cost that grows with the buffer's size; SB3's
    ``ReplayBuffer.sample`` draws indices uniformly with replacement, at a cost of the
    minibatch's size.  This keeps the buffer's data, index and fill, and swaps its class for
    one that samples as SB3 does, so an off-policy recipe can keep SB3's buffer size.
    """
    buf = train_state.replay_buffer
    return train_state.replace(
        replay_buffer=_uniform_replay_buffer()(size=buf.size, data=buf.data, index=buf.index, full=buf.full)
    )
