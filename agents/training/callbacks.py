"""The training run's Stable-Baselines3 callbacks: evaluation and the pick of ``best_model.zip``,
checkpoints, the progress bar and the weight average.

Each is a plain :class:`~stable_baselines3.common.callbacks.BaseCallback`; :func:`agents.training.sb3.train`
hands them to ``model.learn`` as ``Average``, ``SpecEval``, ``Checkpoint``, ``Progress``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from agents.policies.agent import TrainedAgent
from agents.training.config import TrainConfig
from agents.training.evaluations import EvaluationLog
from agents.training.saving import PolicyAverage, averaged, next_multiple, save_model, save_run

__all__ = ["SpecEval", "Checkpoint", "Progress", "Average"]


class SpecEval(BaseCallback):
    """Every ``eval_freq`` environment steps: the validation suite and the benchmark protocol on the
    training profile, kept by the core's :class:`~agents.training.evaluations.EvaluationLog`;
    ``best_model.zip`` is the best on validation (``cfg.select_on``).  Each evaluation is passed
    to ``on_eval``.  At the stop at spec, learning ends: the model just scored is the final one."""

    def __init__(
        self,
        cfg: TrainConfig,
        run_dir: Path,
        t_start: float,
        on_eval: Callable[[dict[str, Any]], None] | None = None,
        average: PolicyAverage | None = None,
    ) -> None:
        super().__init__()
        self.cfg, self.run_dir, self.on_eval, self.average = cfg, run_dir, on_eval, average
        self.log = EvaluationLog(cfg, run_dir, t_start)

    def _on_training_start(self) -> None:
        self.due = next_multiple(self.num_timesteps, self.cfg.eval_freq)

    def _on_step(self) -> bool:
        if self.cfg.eval_freq and self.num_timesteps >= self.due:
            self.evaluate()
            self.due = next_multiple(self.num_timesteps, self.cfg.eval_freq)
        return not self.log.stopped

    def evaluate(self) -> None:
        """One evaluation, of the averaged weights where the run averages them."""
        with averaged(self.average):
            self._evaluate()

    def _evaluate(self) -> None:
        entry, better = self.log.evaluate(TrainedAgent(self.model, self.cfg.dt, self.cfg), self.num_timesteps)
        val, lab = entry["validation"], entry["lab_square"]
        self.logger.record("eval/validation_passed", val["passed"])
        self.logger.record("eval/validation_mean_iae", val["mean_iae"])
        for k, key in (("t_p", "peak_time_s"), ("PO", "overshoot_pct"), ("e_ss", "steady_state_error_deg")):
            v = lab[key]
            self.logger.record(f"eval/lab_square_{k}", v if math.isfinite(v) else 1e3)
        self.logger.record("eval/tests_passed", entry["passed"])
        self.logger.record("eval/mean_iae", entry["mean_iae"])
        if self.on_eval is not None:
            self.on_eval(entry)
        if better:
            save_model(self.model, self.run_dir / "best_model.zip")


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
