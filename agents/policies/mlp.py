"""A trained MLP policy that predicts with numpy alone: what the JAX engine exports.

``halfquad train --engine jax`` writes each model as an ``.npz`` file of plain arrays
(the layers' weights and biases, the activation, the log standard deviation of the
Gaussian), with the run's ``config.yaml`` beside it.  :class:`MlpPolicy` loads it and
answers SB3's ``predict``, so ``halfquad eval``, ``compare``, ``run --hardware`` and the
protocol take it like any other policy, on a machine without JAX.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from halfquad_gym.fileio import atomic_path

__all__ = ["MlpPolicy", "ACTIVATIONS", "save_mlp", "load_mlp"]

#: the hidden layers' activations an exported policy may name
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "swish": lambda x: x / (1.0 + np.exp(-x)),
}
#: the format of the exported file
FORMAT = "halfquad-mlp-1"


class MlpPolicy:
    """A Gaussian MLP policy: hidden layers, a linear mean, clipped to the action box.

    Parameters
    ----------
    weights, biases : list of ndarray
        One ``(n_in, n_out)`` matrix and one ``(n_out,)`` vector per layer; the last layer is the mean.
    activation : str
        One of :data:`ACTIVATIONS`, applied after every layer but the last.
    log_std : ndarray
        The Gaussian's log standard deviation, per action (used when ``deterministic=False``).
    dt : float
        The control period it was trained at, s.
    squash : bool
        ``tanh`` on the mean (SAC's and TD3's squashed actors) instead of a clip.
    """

    def __init__(
        self,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
        activation: str,
        log_std: np.ndarray,
        dt: float,
        squash: bool = False,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; allowed: {sorted(ACTIVATIONS)}")
        if not weights or len(weights) != len(biases):
            raise ValueError("an MLP policy needs one bias per weight matrix, and at least one layer")
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            if w.ndim != 2 or b.shape != (w.shape[1],) or (i and w.shape[0] != weights[i - 1].shape[1]):
                raise ValueError(f"layer {i} has weights {w.shape} and bias {b.shape}, which do not chain")
        self.weights = [np.asarray(w, dtype=np.float64) for w in weights]
        self.biases = [np.asarray(b, dtype=np.float64) for b in biases]
        self.activation = activation
        self.log_std = np.asarray(log_std, dtype=np.float64)
        self.dt = float(dt)
        self.squash = bool(squash)
        self._rng = np.random.default_rng(0)

    def mean(self, obs: Any) -> np.ndarray:
        """The policy's mean action for ``(n, obs_dim)`` or ``(obs_dim,)`` observations, before the clip."""
        x = np.asarray(obs, dtype=np.float64)
        act = ACTIVATIONS[self.activation]
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            x = act(x @ w + b)
        return x @ self.weights[-1] + self.biases[-1]

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        """SB3's predictor protocol: float32 actions in [-1, 1]."""
        a = self.mean(obs)
        if not deterministic:
            a = a + np.exp(self.log_std) * self._rng.standard_normal(a.shape)
        a = np.tanh(a) if self.squash else np.clip(a, -1.0, 1.0)
        return a.astype(np.float32), state


def save_mlp(policy: MlpPolicy, path: str | Path) -> Path:
    """Write ``policy`` as an ``.npz`` of plain arrays (atomically)."""
    path = Path(path)
    meta = {
        "format": FORMAT,
        "activation": policy.activation,
        "dt": policy.dt,
        "squash": policy.squash,
        "layers": len(policy.weights),
    }
    arrays: dict[str, Any] = {f"w{i}": w for i, w in enumerate(policy.weights)}
    arrays |= {f"b{i}": b for i, b in enumerate(policy.biases)}
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), log_std=policy.log_std, **arrays)
    return path


def load_mlp(path: str | Path) -> MlpPolicy:
    """An :class:`MlpPolicy` from a file of :func:`save_mlp`; errors name what is wrong with the file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no exported policy at {path}")
    with np.load(path, allow_pickle=False) as data:
        if "meta" not in data:
            raise ValueError(f"{path} is not an exported policy (no 'meta' entry); write it with save_mlp")
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path} has format {meta.get('format')!r}; this version reads {FORMAT!r}")
        n = int(meta["layers"])
        weights = [data[f"w{i}"] for i in range(n)]
        biases = [data[f"b{i}"] for i in range(n)]
        log_std = data["log_std"]
    return MlpPolicy(weights, biases, meta["activation"], log_std, meta["dt"], meta.get("squash", False))
