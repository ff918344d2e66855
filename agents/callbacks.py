"""The training run's Stable-Baselines3 callbacks: evaluation and the pick of ``best_model.zip``,
checkpoints, the progress bar and the weight average.

Each is a plain :class:`~stable_baselines3.common.callbacks.BaseCallback`; :func:`agents.train.train`
hands them to ``model.learn`` as ``Average``, ``SpecEval``, ``Checkpoint``, ``Progress``.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from halfquad_gym.fileio import atomic_write_text

from .agent import TrainedAgent
from .checkpoints import (
    PolicyAverage,
    averaged,
    evaluation_entry,
    evaluation_line,
    next_multiple,
    save_model,
    save_run,
    score_policy,
    selection_score,
)
from .config import TrainConfig

__all__ = ["SpecEval", "Checkpoint", "Progress", "Average"]


class SpecEval(BaseCallback):
    """Every ``eval_freq`` environment steps: the validation suite and the benchmark protocol on the
    training profile; ``best_model.zip`` is the best on validation (``cfg.select_on``).  Each
    evaluation is appended to ``evaluations.json`` and passed to ``on_eval``."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, t_start: float,
                 on_eval: Callable[[dict[str, Any]], None] | None = None,
                 average: PolicyAverage | None = None) -> None:  # fmt: skip
        super().__init__()
        self.cfg, self.run_dir, self.t_start, self.on_eval, self.average = cfg, run_dir, t_start, on_eval, average
        self.best: tuple[int, float] | None = None
        self.history: list[dict[str, Any]] = []
        path = run_dir / "evaluations.json"
        if path.exists():
            self.history = json.loads(path.read_text())
            if self.history:
                self.best = max(selection_score(h) for h in self.history)

    def _on_training_start(self) -> None:
        self.due = next_multiple(self.num_timesteps, self.cfg.eval_freq)

    def _on_step(self) -> bool:
        if self.cfg.eval_freq and self.num_timesteps >= self.due:
            self.evaluate()
            self.due = next_multiple(self.num_timesteps, self.cfg.eval_freq)
        return True

    def evaluate(self) -> None:
        """One evaluation, of the averaged weights where the run averages them."""
        with averaged(self.average):
            self._evaluate()

    def _evaluate(self) -> None:
        cfg = self.cfg
        agent = TrainedAgent(self.model, cfg.dt, cfg)
        s, lab, val = score_policy(agent, cfg)
        self.logger.record("eval/validation_passed", val["passed"])
        self.logger.record("eval/validation_mean_iae", val["mean_iae"])
        for k, key in (("t_p", "peak_time_s"), ("PO", "overshoot_pct"), ("e_ss", "steady_state_error_deg")):
            v = lab[key]
            self.logger.record(f"eval/lab_square_{k}", v if math.isfinite(v) else 1e3)
        self.logger.record("eval/tests_passed", s["passed"])
        self.logger.record("eval/mean_iae", s["mean_iae"])
        entry = evaluation_entry(self.num_timesteps, self.t_start, s, lab, val, cfg.select_on)
        self.history.append(entry)
        if self.on_eval is not None:
            self.on_eval(entry)
        atomic_write_text(self.run_dir / "evaluations.json", json.dumps(self.history, indent=1))
        score = selection_score(entry)
        better = self.best is None or score > self.best
        if better:
            self.best = score
            save_model(self.model, self.run_dir / "best_model.zip")
        print(evaluation_line(entry, better), file=sys.stderr, flush=True)


class Checkpoint(BaseCallback):
    """Every ``checkpoint_freq`` environment steps: model, replay buffer, config (atomically)."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, t_start: float, average: PolicyAverage | None = None) -> None:
        super().__init__()
        self.cfg, self.run_dir, self.t_start, self.average = cfg, run_dir, t_start, average

    def _on_training_start(self) -> None:
        self.due = next_multiple(self.num_timesteps, self.cfg.checkpoint_freq)

    def _on_step(self) -> bool:
        if self.cfg.checkpoint_freq and self.num_timesteps >= self.due:
            save_run(self.model, self.cfg, self.run_dir, self.t_start, self.average)
            self.due = next_multiple(self.num_timesteps, self.cfg.checkpoint_freq)
        return True


class Progress(BaseCallback):
    """A progress bar over the run's whole step count (a resumed run starts where it stopped)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="steps", smoothing=0.05)
        self.last = self.num_timesteps

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.last)
        self.last = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class Average(BaseCallback):
    """Folds the weights into their average after every vector step (before the evaluations see it)."""

    def __init__(self, average: PolicyAverage | None) -> None:
        super().__init__()
        self.average = average

    def _on_step(self) -> bool:
        if self.average is not None:
            self.average.update()
        return True
