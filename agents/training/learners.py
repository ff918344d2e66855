"""Several learners for one run: their seeds, and which one the run keeps, decided on validation alone.

A run of ``learners = N`` trains N learners of the same recipe from N seeds, side by side,
and keeps one: the first to stop at spec (the fewest evaluations; between two that stop at
the same evaluation, the lower learner); where none stops, the one whose last evaluation
ranks best on validation (:func:`~agents.training.evaluations.selection_score`).  The
choice reads the learners' ``evaluations.json`` histories only, never the protocol's
tests, and never the clock: it is the same whichever learner runs faster, on one core or
on N.  So a learner that has not stopped may end as soon as it has passed the evaluation
where another stopped.

Learner 1 trains with the run's seed itself (one learner is the run of one seed, as
before); learner ``k > 1`` with ``numpy.random.SeedSequence([seed, k - 1])``'s first word.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .evaluations import selection_score

if TYPE_CHECKING:
    pass

__all__ = [
    "LEARNERS_FILE",
    "LearnerFailed",
    "learner_log",
    "learner_seed",
    "Choice",
    "choose_learner",
    "learners_of",
    "describe_learners",
]

#: the file of a run of several learners that says which one it kept and why
LEARNERS_FILE = "learners.json"


def learner_seed(seed: int, k: int) -> int:
    """The seed of learner ``k`` (1-based) of a run of ``seed``: the seed itself for learner 1."""
    if k < 1:
        raise ValueError(f"learners count from 1, got learner {k}")
    return int(seed) if k == 1 else int(np.random.SeedSequence([int(seed), k - 1]).generate_state(1)[0])


def learner_log(run_dir: Path) -> Path:
    """Where a learner's output goes: ``learner-K.log`` beside its folder ``learner-K``."""
    return run_dir.with_name(run_dir.name + ".log")


class LearnerFailed(RuntimeError):
    """A learner's process ended with an error; the message gives its last line and its log."""

    def __init__(self, learner: int, seed: int, code: int, log: Path) -> None:
        lines = [ln for ln in log.read_text().splitlines() if ln.strip()] if log.exists() else []
        last = lines[-1].strip() if lines else "no output"
        super().__init__(f"learner {learner} (seed {seed}) failed (exit code {code}): {last} (its output: {log})")


def _stop_index(history: list[dict[str, Any]]) -> int | None:
    return next((i for i, e in enumerate(history) if "stopped" in e), None)


@dataclass(frozen=True)
class Choice:
    """The learner a run keeps (0-based ``index``) and why."""

    index: int
    reason: str


def choose_learner(histories: list[list[dict[str, Any]]], finished: list[bool]) -> Choice | None:
    """The learner to keep, once the histories decide it; None while they do not yet.

    ``histories[i]`` is learner i's evaluations so far, ``finished[i]`` whether it has
    ended on its own (stopped, or at its budget).  A learner that stopped at evaluation
    ``s`` wins once every other learner has stopped, finished, or passed evaluation ``s``
    (a lower learner that stops at ``s`` too is kept first).  Where every learner finished
    without a stop, the best last evaluation on validation wins (the lower learner on a tie).
    """
    if len(histories) != len(finished) or not histories:
        raise ValueError(f"one finished flag per learner: {len(histories)} histories, {len(finished)} flags")
    stops = [_stop_index(h) for h in histories]
    stopped = [(s, i) for i, s in enumerate(stops) if s is not None]
    if stopped:
        s, i = min(stopped)
        undecided = [
            j for j, h in enumerate(histories) if j != i and stops[j] is None and not finished[j] and len(h) <= s
        ]
        if undecided:
            return None
        steps = histories[i][s]["timesteps"]
        return Choice(i, f"the first to stop at spec (evaluation {s + 1}, {steps} steps)")
    if not all(finished):
        return None
    if not any(histories):
        return Choice(0, "no learner evaluated: the first")
    scores = [selection_score(h[-1]) if h else (-1, float("-inf")) for h in histories]
    i = max(range(len(histories)), key=lambda j: (scores[j], -j))
    return Choice(i, "none stopped at spec: the best last evaluation on validation")


def learners_of(run_dir: Path) -> dict[str, Any] | None:
    """A run's ``learners.json`` (``kept``, ``reason``, one entry per learner), or None: it trained one learner."""
    path = Path(run_dir) / LEARNERS_FILE
    return json.loads(path.read_text()) if path.exists() else None


def describe_learners(record: dict[str, Any]) -> str:
    """Which learner the run kept and why, then a line per learner: its seed and where it ended."""
    n, k = len(record["learners"]), record["kept"]
    lines = [f"kept learner {k} of {n}: {record['reason']}"]
    for e in record["learners"]:
        if not e["evaluations"]:
            end = "ran no evaluation"
        else:
            end = f"{'stopped at spec' if e['stopped'] else 'ended'} at {e['timesteps']} steps"
        lines.append(f"  learner {e['learner']} (seed {e['seed']}): {end}{', kept' if e['learner'] == k else ''}")
    return "\n".join(lines)
