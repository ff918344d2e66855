"""Loading trained agents for evaluation: the model plus the environment settings it was trained with."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .config import TrainConfig, algo_class

__all__ = ["load_agent", "TrainedAgent", "export_for_inference", "model_file", "MODEL_SUFFIXES"]

#: the files a run directory keeps its models in: SB3's ``.zip``, the JAX engine's ``.npz`` (agents.mlp_policy)
MODEL_SUFFIXES = (".zip", ".npz")


def model_file(run_dir: str | Path, name: str = "best_model") -> Path:
    """A run directory's model ``name`` (``best_model`` or ``model``): its ``.zip`` (SB3) or ``.npz`` (the
    JAX engine), whichever it holds (the ``.zip`` path where it holds neither)."""
    run_dir = Path(run_dir)
    for suffix in MODEL_SUFFIXES:
        if (run_dir / f"{name}{suffix}").exists():
            return run_dir / f"{name}{suffix}"
    return run_dir / f"{name}.zip"


class TrainedAgent:
    """A trained model with ``predict`` and the control period ``dt`` it was trained at: an SB3 model, or
    the JAX engine's :class:`~agents.mlp_policy.MlpPolicy`.

    An agent trained with an action history (``config.action_history = K``) keeps it in
    SB3's ``state``, an ``(n, K)`` array of its past commands, and sees the task's
    observation with them appended (:func:`agents.history.augment`), as in training.
    """

    def __init__(self, model: Any, dt: float, config: TrainConfig) -> None:
        self.model = model
        self.dt = dt
        self.config = config

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]:
        """SB3's predictor protocol; ``state`` is the action history where the agent has one."""
        k = self.config.action_history
        if not k:
            action, _ = self.model.predict(obs, deterministic=deterministic)
            return action, state
        from baselines.common import stateful_inputs

        from .history import augment

        o, single, start, h = stateful_inputs(obs, state, episode_start, k)
        aug, nxt = augment(o, h, start)
        action, _ = self.model.predict(aug, deterministic=deterministic)
        return (action[0] if single else action), nxt


def load_agent(path: str | Path) -> TrainedAgent:
    """Load ``model.zip`` / ``best_model.zip`` (or the JAX engine's ``.npz``) and the ``config.yaml`` beside it.

    Parameters
    ----------
    path : str or Path
        The model file, or a run directory (then its best model).
    """

    path = Path(path)
    if path.is_dir():
        path = model_file(path, "best_model")
    if path.suffix not in MODEL_SUFFIXES:
        raise ValueError(f"{path}: a trained agent is a {' or '.join(MODEL_SUFFIXES)} file, or its run directory")
    if not path.exists():
        raise FileNotFoundError(f"no trained agent at {path}")
    cfg_path = path.parent / "config.yaml"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{path} has no config.yaml beside it; it is needed to rebuild the environment")
    cfg = TrainConfig.load(cfg_path)
    if path.suffix == ".npz":
        from .mlp_policy import load_mlp

        return TrainedAgent(load_mlp(path), cfg.dt, cfg)
    model = algo_class(cfg.algo).load(path, device="cpu")
    return TrainedAgent(model, cfg.dt, cfg)


def export_for_inference(src: str | Path, dst: str | Path) -> Path:
    """Write a copy of a trained agent's ``.zip`` without its optimizers' state, for shipping.

    ``predict`` needs only the policy's weights; the optimizers' moment estimates (Adam's
    two per weight) matter only to go on training.  SB3's loader needs an optimizer in the
    file, so each one is saved fresh (its settings, no state): the copy loads and predicts
    exactly like the original, at about half its size.  The training machine's
    TensorBoard folder is dropped too.  Keep the original to resume training.  Written
    atomically.

    Parameters
    ----------
    src, dst : str or Path
        The trained agent's ``.zip`` (with its ``config.yaml`` beside it), and the copy.
    """
    from halfquad_gym.fileio import atomic_path

    model = load_agent(src).model
    parts = [getattr(getattr(model, name, None), "optimizer", None) for name in ("actor", "critic", "policy")]
    for opt in [*parts, getattr(model, "ent_coef_optimizer", None)]:  # SAC tunes its entropy weight too
        if opt is not None:
            opt.state.clear()  # the moment estimates; the settings (param_groups) stay
    model.tensorboard_log = None  # the training machine's log folder
    dst = Path(dst)
    with atomic_path(dst, suffix=".zip") as tmp:
        model.save(tmp)
    return dst
