"""What every baseline controller shares: reading observations, writing actions."""

from __future__ import annotations

from typing import Any

import numpy as np

from halfquad_gym.task import OBS, OBS_NAMES, setpoint_moved

__all__ = ["as_batch", "to_action", "episode_mask", "stateful_inputs", "new_setpoint", "OBS"]


def as_batch(obs: Any) -> tuple[np.ndarray, bool]:
    """Observations as an ``(n, 5)`` float array, and whether the input was a single one."""
    a = np.asarray(obs, dtype=np.float64)
    single = a.ndim == 1
    a = np.atleast_2d(a)
    if a.ndim != 2 or a.shape[1] != len(OBS_NAMES):
        raise ValueError(f"observations must have shape ({len(OBS_NAMES)},) or (n, {len(OBS_NAMES)}), got {a.shape}")
    return a, single


def to_action(volts: np.ndarray, voltage_limit: float, single: bool) -> np.ndarray:
    """Voltages, V, as normalised actions in [-1, 1] (saturated like the amplifier)."""
    act = np.clip(volts / voltage_limit, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
    return act[0] if single else act


def episode_mask(episode_start: Any, n: int) -> np.ndarray:
    """``episode_start`` as a bool array of length ``n`` (all True if None)."""
    if episode_start is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(episode_start, dtype=bool).reshape(-1)
    if m.size == 1 and n > 1:
        m = np.full(n, bool(m[0]))
    if m.size != n:
        raise ValueError(f"episode_start must have {n} entries, got {m.size}")
    return m


def stateful_inputs(
    obs: Any, state: Any, episode_start: Any, width: int
) -> tuple[np.ndarray, bool, np.ndarray, np.ndarray]:
    """Batch, single flag, episode-start mask and an ``(n, width)`` state for a stateful policy.

    With no ``state`` every row starts an episode.
    """
    o, single = as_batch(obs)
    n = o.shape[0]
    start = episode_mask(episode_start, n) if state is not None else np.ones(n, dtype=bool)
    st = np.zeros((n, width)) if state is None else np.array(state, dtype=float).reshape(n, width)
    return o, single, start, st


def new_setpoint(obs: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Rows whose setpoint is new this period: an episode start, or a reference step."""
    return start | setpoint_moved(obs)
