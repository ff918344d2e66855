"""Loading trained agents for evaluation: the model plus the environment settings it was trained with.

The settings come from the first of:

- the ``config.yaml`` beside the model (a run of ``halfquad train``);
- rl-zoo3's ``<env id>/args.yml`` and ``config.yml`` beside it (``python -m rl_zoo3.train``):
  the algorithm and the env's ``env_kwargs``;
- none: an SB3 model that a user's own script saved.  It is scored with the task's
  defaults (a control period of 0.02 s, or the one given), and its algorithm is read
  from the file.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import yaml

from agents.training.config import ALGOS, TrainConfig, algo_class

__all__ = ["load_agent", "agent_config", "TrainedAgent", "export_for_inference", "model_file", "MODEL_SUFFIXES"]

#: the files a run directory keeps its models in: SB3's ``.zip``, the JAX engine's ``.npz`` (agents.policies.mlp)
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
    the JAX engine's :class:`~agents.policies.mlp.MlpPolicy`.

    An agent trained with an action history (``config.action_history = K``) keeps it in
    SB3's ``state``, an ``(n, K)`` array of its past commands, and sees the task's
    observation with them appended (:func:`agents.policies.action_history.augment`), as in training.
    """

    def __init__(self, model: Any, dt: float, config: TrainConfig, source: str = "config.yaml") -> None:
        self.model = model
        self.dt = dt
        self.config = config
        #: where the settings came from: "config.yaml", "rl-zoo3" or "defaults" (see :func:`agent_config`)
        self.source = source

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]:
        """SB3's predictor protocol; ``state`` is the action history where the agent has one."""
        k = self.config.action_history
        if not k:
            action, _ = self.model.predict(obs, deterministic=deterministic)
            return action, state
        from agents.policies.action_history import augment
        from baselines.common import stateful_inputs

        o, single, start, h = stateful_inputs(obs, state, episode_start, k)
        aug, nxt = augment(o, h, start)
        action, _ = self.model.predict(aug, deterministic=deterministic)
        return (action[0] if single else action), nxt


class _ZooLoader(yaml.SafeLoader):
    """PyYAML's safe loader, plus the one tag rl-zoo3 writes: an ``OrderedDict`` as a list of pairs."""


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
    lambda loader, node: dict(loader.construct_sequence(node.value[0], deep=True)) if node.value else {},
)


def _read_zoo(path: Path, what: str) -> dict[str, Any]:
    try:
        data = yaml.load(path.read_text(), Loader=_ZooLoader)  # noqa: S506 (a safe loader with one more tag)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not rl-zoo3's {what} ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not rl-zoo3's {what} (a mapping)")
    return data


#: a key of SB3's saved ``data`` that only each algorithm's models hold
_ALGO_MARKS = {"sac": "target_entropy", "td3": "policy_delay", "ppo": "clip_range"}


def _sb3_data(path: Path) -> dict[str, Any]:
    """The ``data`` entry of an SB3 ``.zip``; ``ValueError`` in one line for a file that is no model."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError):
        data = None
    if not isinstance(data, dict) or "policy_class" not in data:
        raise ValueError(f"{path}: not a Stable-Baselines3 model (a zip with the 'data' entry that model.save writes)")
    return data


def _sb3_algo(path: Path) -> str:
    """The algorithm of an SB3 ``.zip`` with no settings beside it, from what its ``data`` holds."""
    data = _sb3_data(path)
    found = [algo for algo, key in _ALGO_MARKS.items() if key in data]
    if len(found) != 1:
        module = data["policy_class"].get("__module__", "?") if isinstance(data["policy_class"], dict) else "?"
        raise ValueError(f"{path}: an SB3 model of another algorithm ({module}); allowed: {', '.join(ALGOS)}")
    return found[0]


def agent_config(path: str | Path, dt: float | None = None) -> tuple[TrainConfig, str]:
    """The settings a model at ``path`` was trained with, and where they came from.

    Returns ``(config, source)``; ``source`` is ``"config.yaml"`` (a run of ``halfquad
    train``), ``"rl-zoo3"`` (its ``<env id>/args.yml`` beside the model) or ``"defaults"``
    (none found: the task's defaults, at control period ``dt`` where given).  A Zoo run
    whose wrappers change what the policy sees (``normalize``, ``frame_stack``,
    ``env_wrapper``) raises ``ValueError``: its observation is not the task's.
    """
    path = Path(path)
    if (path.parent / "config.yaml").exists():
        return TrainConfig.load(path.parent / "config.yaml"), "config.yaml"
    zoo = sorted(path.parent.glob("*/args.yml"))
    if len(zoo) > 1:
        raise ValueError(f"{path}: more than one rl-zoo3 args.yml beside it ({', '.join(map(str, zoo))})")
    fields: dict[str, Any] = {"action_history": 0}
    if zoo:
        args = _read_zoo(zoo[0], "args.yml")
        conf = (
            _read_zoo(zoo[0].with_name("config.yml"), "config.yml") if zoo[0].with_name("config.yml").exists() else {}
        )
        changes = [k for k in ("normalize", "frame_stack", "env_wrapper") if conf.get(k)]
        if changes:
            raise ValueError(
                f"{zoo[0].parent}: the Zoo run used {', '.join(changes)}, which changes the observation; "
                "allowed: runs on HalfQuadYaw-v1's own (agents/hyperparams/*.yml)"
            )
        env_kwargs = args.get("env_kwargs") or {}
        if not isinstance(env_kwargs, dict):
            raise ValueError(f"{zoo[0]}: env_kwargs is not a mapping")
        algo = str(args.get("algo", ""))
        if algo not in ALGOS:
            raise ValueError(f"{zoo[0]}: algo {algo!r}; allowed: {', '.join(ALGOS)}")
        fields.update(algo=algo, dt=float(env_kwargs.get("dt", 0.02)))
        for key in ("profile", "reference", "reward_weights"):
            if key in env_kwargs:
                fields[key] = env_kwargs[key]
        return TrainConfig(**fields), "rl-zoo3"
    if path.suffix == ".npz":
        raise FileNotFoundError(f"{path} has no config.yaml beside it; the JAX engine's models need it")
    fields.update(algo=_sb3_algo(path), dt=0.02 if dt is None else float(dt))
    return TrainConfig(**fields), "defaults"


def load_agent(path: str | Path, dt: float | None = None) -> TrainedAgent:
    """Load ``model.zip`` / ``best_model.zip`` (or the JAX engine's ``.npz``) and its settings (:func:`agent_config`).

    Parameters
    ----------
    path : str or Path
        The model file, or a run directory (then its best model).
    dt : float, optional
        The control period of a model that comes with no settings at all (default 0.02 s).
    """

    path = Path(path)
    if path.is_dir():
        path = model_file(path, "best_model")
    if path.suffix not in MODEL_SUFFIXES:
        raise ValueError(f"{path}: a trained agent is a {' or '.join(MODEL_SUFFIXES)} file, or its run directory")
    if not path.exists():
        raise FileNotFoundError(f"no trained agent at {path}")
    cfg, source = agent_config(path, dt)
    if path.suffix == ".npz":
        from agents.policies.mlp import load_mlp

        return TrainedAgent(load_mlp(path), cfg.dt, cfg, source)
    _sb3_data(path)  # a zip that is no SB3 model fails here, in one line
    model = algo_class(cfg.algo).load(path, device="cpu")
    _check_inputs(path, model, cfg.action_history)
    return TrainedAgent(model, cfg.dt, cfg, source)


def _check_inputs(path: Path, model: Any, history: int) -> None:
    """The model reads the task's observation (with its action history): a one-line error otherwise."""
    from halfquad_gym.task import OBS_NAMES

    want = len(OBS_NAMES) + history
    shape = getattr(model.observation_space, "shape", None)
    if shape != (want,):
        raise ValueError(
            f"{path}: the model reads observations of shape {shape}; HalfQuadYaw-v1 gives ({want},)"
            + (f" with its {history}-command history" if history else "")
        )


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
