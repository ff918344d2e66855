"""What a training run writes and how it ranks its evaluations: atomic model, replay-buffer and
average saves, the checkpoint of a whole run, the weight average (Polyak) and the score that
picks ``best_model.zip``.  :mod:`agents.train` and :mod:`agents.callbacks` both use them.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from halfquad_gym.fileio import atomic_path

from .config import TrainConfig

__all__ = ["save_model", "save_replay_buffer", "save_average", "save_run", "spec_score", "selection_score",
           "PolicyAverage", "averaged", "next_multiple", "score_policy", "evaluation_entry",
           "evaluation_line", "score_run"]  # fmt: skip


# --------------------------------------------------------------------------- periodic evaluations
def score_policy(policy: Any, cfg: TrainConfig) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """One periodic evaluation of ``policy`` on the training profile: the protocol's summary, its
    ``lab_square`` record, and the summary that ranks it (the validation suite's, or the protocol's
    where ``cfg.select_on`` says so)."""
    from halfquad_gym.benchmark import run_protocol, run_validation

    card = run_protocol(policy, profile=cfg.profile, dt=cfg.dt, record=False)
    lab = next(r for r in card.records if r["test"] == "lab_square")
    s = card.summary()
    val = (run_validation(policy, profile=cfg.profile, dt=cfg.dt, n_plants=cfg.validation_plants).summary()
           if cfg.select_on == "validation" else s)  # fmt: skip
    return s, lab, val


def evaluation_entry(steps: int, t_start: float, s: dict[str, Any], lab: dict[str, Any], val: dict[str, Any],
                     suite: str) -> dict[str, Any]:  # fmt: skip
    """An ``evaluations.json`` entry from :func:`score_policy`'s results, ``t_start`` the run's start (epoch s)."""
    now = time.time()
    return {
        "timesteps": int(steps),
        "wall_s": now - t_start,
        "clock": now,  # the epoch time it was scored: a benchmark's cold-start clock reads it
        "passed": s["passed"],
        "tests": s["tests"],
        "mean_iae": s["mean_iae"],
        "lab_square_passed": bool(lab["passed"]),
        "lab_square": {k: lab[k] for k in ("peak_time_s", "overshoot_pct", "steady_state_error_deg")},
        "validation": {"suite": suite, "passed": val["passed"], "tests": val["tests"], "mean_iae": val["mean_iae"]},
    }


def evaluation_line(entry: dict[str, Any], better: bool, prefix: str = "") -> str:
    """The console line of an evaluation."""
    from halfquad_gym.metrics import spec_text

    lab, val = entry["lab_square"], entry["validation"]
    return (f"[{prefix}eval {entry['timesteps']:>7d} steps, {entry['wall_s']:6.1f} s] "
            f"lab_square t_p {lab['peak_time_s']:.2f} s  PO {spec_text('overshoot_pct', lab['overshoot_pct'])} %  "
            f"e_ss {lab['steady_state_error_deg']:.2f} deg  tests passed {entry['passed']}/{entry['tests']}  "
            f"IAE {entry['mean_iae']:.3f}  validation {val['passed']}/{val['tests']}, IAE {val['mean_iae']:.3f}"
            f"{'  (best)' if better else ''}")  # fmt: skip


def save_model(model: Any, path: Path) -> None:
    """Save an SB3 model atomically (``model.save`` to a temporary file, then rename)."""
    with atomic_path(path, suffix=".zip") as tmp:
        model.save(tmp)


def save_replay_buffer(model: Any, path: Path) -> None:
    """Save an off-policy model's replay buffer atomically (PPO has none)."""
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        with atomic_path(path, suffix=".pkl") as tmp:
            model.save_replay_buffer(tmp)


def spec_score(summary: dict[str, Any]) -> tuple[int, float]:
    """Ranking of an evaluation summary: tests passing every spec, then lower mean IAE."""
    return summary["passed"], -summary["mean_iae"]


def selection_score(entry: dict[str, Any]) -> tuple[int, float]:
    """What ranks an ``evaluations.json`` entry for ``best_model.zip``: its validation score (its protocol
    score in runs from before the validation suite)."""
    return spec_score(entry.get("validation", entry))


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


def score_run(run_dir: Path, cfg: TrainConfig, baselines: bool = True) -> None:
    """Score a run's best model (``.zip`` or ``.npz``) and its final one with the protocol; write the scorecards
    and the plot; print them beside PD and LQI."""
    from baselines import make_baseline
    from halfquad_gym.benchmark import run_protocol
    from halfquad_gym.params import get_profile
    from halfquad_gym.plots import plot_step_response

    from .agent import load_agent, model_file
    from .evaluate import summary_table

    agent = load_agent(model_file(run_dir, "best_model"))
    nominal = get_profile(cfg.profile).nominal
    if not cfg.eval_freq:  # no evaluation ran: the best model is the final one
        picked = "the final model, no evaluations"
    else:
        picked = "best on validation" if cfg.select_on == "validation" else "best on the protocol"
    card = run_protocol(agent, profile=cfg.profile, dt=cfg.dt, name=f"{cfg.algo} (best_model: {picked})")
    card.save_json(run_dir / "scorecard.json")
    card.save_markdown(run_dir / "scorecard.md")
    plot_step_response(card, run_dir / "step_response.png")
    final = run_protocol(load_agent(model_file(run_dir, "model")), profile=cfg.profile, dt=cfg.dt,
                         name=f"{cfg.algo} (final model)", record=False)  # fmt: skip
    final.save_json(run_dir / "scorecard_final.json")
    if not baselines:
        return
    cards = [card, final] + [
        run_protocol(make_baseline(b, cfg.dt, nominal), profile=cfg.profile, dt=cfg.dt, name=b) for b in ("pd", "lqi")
    ]
    print()
    print(card.to_markdown())
    print()
    print(summary_table(cards))
    print(f"\nrun directory: {run_dir}")
