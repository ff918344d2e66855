"""A training run's directory, one layout for both engines: its name, the final model as best where no
evaluation picked one, and the final scoring beside PD and LQI.

``runs/HalfQuadYaw-v1__<algo>__<seed>__<time>/`` (``__jax`` at the end for the JAX
engine) holds ``config.yaml``, ``evaluations.json``, ``model`` and ``best_model`` (``.zip``
from SB3, ``.npz`` from JAX), ``scorecard.json`` / ``.md``, ``scorecard_final.json`` and
``step_response.png``.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path
from typing import Any

from halfquad_gym import ENV_ID
from halfquad_gym.fileio import atomic_path
from halfquad_gym.params import get_profile, is_profile_file

from .evaluations import stop_of
from .learners import describe_learners, learners_of

__all__ = ["run_dir_for", "keep_final_as_best", "score_run", "print_randomization"]


def run_dir_for(cfg: Any, stamp: str | None = None) -> Path:
    """The run directory of ``cfg``: ``<out>/HalfQuadYaw-v1__<algo>__<seed>__<stamp>``, ``__jax`` for the JAX
    engine (``stamp``: the start time, shared by the seeds of one call)."""
    stamp = stamp or time.strftime("%Y%m%d-%H%M%S")
    return Path(cfg.out) / f"{ENV_ID}__{cfg.algo}__{cfg.seed}__{stamp}{'__jax' if cfg.engine == 'jax' else ''}"


def keep_final_as_best(run_dir: Path) -> None:
    """Where no evaluation saved a ``best_model``, the final ``model`` is it (copied atomically)."""
    from agents.policies.agent import model_file

    final = model_file(run_dir, "model")
    best = run_dir / f"best_model{final.suffix}"
    if not best.exists():
        with atomic_path(best, suffix=final.suffix) as tmp:
            shutil.copyfile(final, tmp)


def score_run(run_dir: Path, cfg: Any, baselines: bool = True) -> None:
    """Score a run's best model (``.zip`` or ``.npz``) and its final one with the protocol; write the scorecards
    and the plot; print them beside PD and LQI, with where the run stopped."""
    from agents.commands.compare import summary_table
    from agents.policies.agent import load_agent, model_file
    from baselines import make_baseline
    from halfquad_gym.benchmark import run_protocol
    from halfquad_gym.params import get_profile
    from halfquad_gym.plots import plot_step_response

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
    stop = stop_of(run_dir)
    at = f"stopped at spec, {stop['timesteps']} steps" if stop else "at the budget"
    final = run_protocol(
        load_agent(model_file(run_dir, "model")),
        profile=cfg.profile,
        dt=cfg.dt,
        name=f"{cfg.algo} (final model, {at})",
        record=False,
    )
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
    if stop:
        print(f"\ntraining stopped at {stop['timesteps']} steps ({stop['wall_s']:.0f} s), {stop['reason']}")
    else:
        print(
            f"\ntraining ran to its budget, {cfg.timesteps} steps (stop at spec: "
            f"{'off' if not cfg.stop_after else 'not reached'})"
        )
    learners = learners_of(run_dir)
    if learners:
        print(describe_learners(learners))
    print(f"run directory: {run_dir}")


def print_randomization(profile: str) -> None:
    """Say what every episode draws, for a profile file with the identification's intervals."""
    prof = get_profile(profile)
    if not prof.randomized or not is_profile_file(profile):
        return
    units = {k: d["unit"] for k, d in prof.nominal.describe().items()}
    drawn = ", ".join(f"{k} in [{a:.4g}, {b:.4g}] {units[k]}" for k, (a, b) in prof.ranges().items())
    print(
        f"every episode draws a plant within the intervals of {profile}: {drawn or 'none (all empty)'}", file=sys.stderr
    )
