"""What the SB3 engine saves: atomic model, replay-buffer and average saves, the checkpoint of a
whole run, and the weight average (Polyak).  :mod:`agents.training.sb3` and :mod:`agents.training.callbacks` both
use them; what both engines share (the evaluations, the pick, the stop, the final scoring) is
:mod:`agents.training`.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from agents.training.config import TrainConfig
from halfquad_gym.fileio import atomic_path

__all__ = ["save_model", "save_replay_buffer", "save_average", "save_run", "PolicyAverage", "averaged", "next_multiple"]


def save_model(model: Any, path: Path) -> None:
    """Save an SB3 model atomically (``model.save`` to a temporary file, then rename)."""
    with atomic_path(path, suffix=".zip") as tmp:
        model.save(tmp)


def save_replay_buffer(model: Any, path: Path) -> None:
    """Save an off-policy model's replay buffer atomically (PPO has none)."""
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        with atomic_path(path, suffix=".pkl") as tmp:
            model.save_replay_buffer(tmp)


# --------------------------------------------------------------------------- weight averaging
class PolicyAverage:
    """An exponential moving average of the weights that ``predict`` uses (Polyak averaging).

    SAC and TD3 act with their actor, PPO with its whole policy.  :meth:`update` after every
    vector step folds the current weights in with ``1 - exp(-n_envs / horizon)``; inside
    :meth:`swapped` the model holds the average, and the training weights come back after.
    :meth:`state` and :meth:`load` keep both across ``--resume``.
    """

    def __init__(self, model: Any, horizon: int, n_envs: int) -> None:
        import torch

        self.module = model.actor if hasattr(model, "actor") else model.policy
        self.keep = math.exp(-n_envs / horizon)
        with torch.no_grad():
            self.average = [p.detach().clone() for p in self.module.parameters()]

    def update(self) -> None:
        import torch

        with torch.no_grad():
            params = [p.detach() for p in self.module.parameters()]
            torch._foreach_mul_(self.average, self.keep)
            torch._foreach_add_(self.average, params, alpha=1.0 - self.keep)

    @contextlib.contextmanager
    def swapped(self) -> Iterator[None]:
        """The model with the averaged weights inside the block, its training weights after it."""
        training = [p.detach().clone() for p in self.module.parameters()]
        self._assign(self.average)
        try:
            yield
        finally:
            self._assign(training)

    def _assign(self, values: list[Any]) -> None:
        """Copy ``values`` into the module's parameters, in place."""
        import torch

        with torch.no_grad():
            for p, v in zip(self.module.parameters(), values, strict=True):
                p.copy_(v)

    def state(self) -> dict[str, Any]:
        return {"training": [p.detach().clone() for p in self.module.parameters()], "average": self.average}

    def load(self, state: dict[str, Any]) -> None:
        """Restore the training weights and the average saved by :meth:`state`."""
        params = list(self.module.parameters())
        if len(state["average"]) != len(params) or any(
            a.shape != p.shape for a, p in zip(state["average"], params, strict=True)
        ):
            raise ValueError("average.pt does not match the model's policy: it belongs to another run")
        self._assign(state["training"])
        self.average = [a.clone() for a in state["average"]]


def averaged(average: PolicyAverage | None) -> contextlib.AbstractContextManager[None]:
    """The averaged weights inside the block where the run averages them; the model as it is otherwise."""
    return average.swapped() if average else contextlib.nullcontext()


def save_average(average: PolicyAverage, path: Path) -> None:
    """The training weights and their average, atomically (what ``--resume`` needs besides model.zip)."""
    import torch

    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(average.state(), tmp)


# --------------------------------------------------------------------------- schedules
def next_multiple(steps: int, every: int) -> int:
    """The first multiple of ``every`` after ``steps`` (never, for ``every = 0``)."""
    return (steps // every + 1) * every if every else 2**62


def save_run(model: Any, cfg: TrainConfig, run_dir: Path, t_start: float, average: PolicyAverage | None = None) -> None:
    """Checkpoint: model, replay buffer, and the config with the wall time so far (each atomically).

    With weight averaging, ``model.zip`` holds the averaged weights (the final model) and
    ``average.pt`` the training weights with their average, for ``--resume``.
    """
    if average is not None:
        save_average(average, run_dir / "average.pt")
    with averaged(average):
        save_model(model, run_dir / "model.zip")
    save_replay_buffer(model, run_dir / "replay_buffer.pkl")
    cfg.wall_s = time.time() - t_start
    cfg.save(run_dir / "config.yaml")
