"""A run's periodic evaluations, one bookkeeping for both engines: score, record, pick, stop.

Every ``eval_freq`` environment steps an engine hands its current policy (the averaged
weights where the run averages them) to :meth:`EvaluationLog.evaluate`, which

1. scores it with the protocol and the validation suite (:func:`score_policy`);
2. appends the entry to ``evaluations.json`` (atomically) and prints its line;
3. says whether it is the best so far on validation (the engine then saves it as
   ``best_model``): tests passed, then lower mean IAE (:func:`selection_score`);
4. says whether the run has reached its stop at spec (:class:`StopRule`): then the
   engine stops learning, and the model it holds, the one just scored, is the final
   model.

Nothing here knows SB3 or JAX: the engines differ only in how they learn and save.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from halfquad_gym.fileio import atomic_write_text

__all__ = [
    "score_policy",
    "evaluation_entry",
    "evaluation_line",
    "spec_score",
    "selection_score",
    "StopRule",
    "EvaluationLog",
    "STOP_AFTER",
    "STOP_SHARE",
    "check_share",
    "stop_of",
]

#: the stop at spec's default: this many evaluations in a row at spec on validation (see :class:`StopRule`)
STOP_AFTER = 3
#: the share of the validation suite's tests that a policy at spec passes (see :class:`StopRule`): 46 of 52
STOP_SHARE = 0.88


def score_policy(policy: Any, cfg: Any) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """One periodic evaluation of ``policy`` on the training profile: the protocol's summary, its
    ``lab_square`` record, and the summary that ranks it (the validation suite's, or the protocol's
    where ``cfg.select_on`` says so)."""
    from halfquad_gym.benchmark import run_protocol, run_protocol_and_validation

    if cfg.select_on == "validation":  # both suites in one batched pass
        card, validation = run_protocol_and_validation(
            policy, profile=cfg.profile, dt=cfg.dt, n_plants=cfg.validation_plants
        )
    else:
        card = validation = run_protocol(policy, profile=cfg.profile, dt=cfg.dt, record=False)
    lab = next(r for r in card.records if r["test"] == "lab_square")
    return card.summary(), lab, validation.summary()


def evaluation_entry(
    steps: int, t_start: float, s: dict[str, Any], lab: dict[str, Any], val: dict[str, Any], suite: str
) -> dict[str, Any]:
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


def evaluation_line(entry: dict[str, Any], better: bool, prefix: str = "", label: str = "eval ") -> str:
    """The console line of an evaluation, within 90 characters: the protocol's pass count and mean IAE, then
    the validation's (``lab_square``'s own metrics are in ``evaluations.json`` and TensorBoard).  ``label``
    leads the step count: ``eval `` (its space pads the count's 7 places), ``learner 2`` for a learner."""
    val = entry["validation"]
    return (
        f"[{prefix}{label}{entry['timesteps']:>7d} steps, {entry['wall_s']:5.0f} s] "
        f"tests {entry['passed']}/{entry['tests']}, IAE {entry['mean_iae']:.3f}; "
        f"validation {val['passed']}/{val['tests']}, IAE {val['mean_iae']:.3f}"
        f"{' (best)' if better else ''}"
    )


def stop_line(entry: dict[str, Any], prefix: str = "") -> str:
    """The console line of the evaluation a run stopped at: where, and the rule it met."""
    return f"{prefix}stopped at {entry['timesteps']} steps, {entry['stopped']}"


def spec_score(summary: dict[str, Any]) -> tuple[int, float]:
    """Ranking of an evaluation summary: tests passing every spec, then lower mean IAE."""
    return summary["passed"], -summary["mean_iae"]


def selection_score(entry: dict[str, Any]) -> tuple[int, float]:
    """What ranks an ``evaluations.json`` entry for ``best_model``: its validation score (its protocol
    score in runs from before the validation suite)."""
    return spec_score(entry.get("validation", entry))


def check_share(v: Any) -> None:
    """A share of the validation's tests, in (0, 1]; ``ValueError`` says so."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1:
        raise ValueError(f"must be a share of the validation's tests in (0, 1], got {v!r}")


@dataclass(frozen=True)
class StopRule:
    """Training stops at spec: once ``after`` evaluations in a row are at spec on validation.

    An evaluation is *at spec* when its ranking suite (the validation suite; the protocol
    itself where ``select_on`` is ``protocol``, then 7 of 7 at the default share) passes at
    least ``share`` of its tests, rounded up.  The validation
    holds cases that no controller passes whole: its +/-100 deg steps from -120 deg and its
    sine at the plants' spread (LQI passes 28 of 52 on ``lab``, MPC 39), so the share is
    what a policy at spec on the protocol reaches there.  ``after = 0`` turns the stop off:
    the run trains to its budget.  The defaults, 3 evaluations at 88 % (46 of 52), were
    chosen on the training seeds 100 to 109 of both engines' default recipes, never on the
    seeds that are reported (``python benchmarks/tune_stop_rule.py``; docs/results/training-studies.md,
    "The stop at spec").
    """

    after: int = STOP_AFTER
    share: float = STOP_SHARE

    def __post_init__(self) -> None:
        if isinstance(self.after, bool) or not isinstance(self.after, int) or self.after < 0:
            raise ValueError(f"stop_after must be an integer >= 0 (0: off), got {self.after!r}")
        try:
            check_share(self.share)
        except ValueError as exc:
            raise ValueError(f"stop_share {exc}") from None

    def needed(self, tests: int) -> int:
        """The tests of ``tests`` that an evaluation at spec passes: ``share`` of them, rounded up."""
        return math.ceil(self.share * tests - 1e-9)

    def at_spec(self, entry: dict[str, Any]) -> bool:
        """The entry passes at least ``share`` of its ranking suite's tests."""
        val = entry.get("validation", entry)
        return val["passed"] >= self.needed(val["tests"])

    def streak(self, history: list[dict[str, Any]]) -> int:
        """How many evaluations at the end of ``history`` are at spec in a row."""
        n = 0
        for entry in reversed(history):
            if not self.at_spec(entry):
                break
            n += 1
        return n

    def reached(self, history: list[dict[str, Any]]) -> bool:
        return self.after > 0 and self.streak(history) >= self.after

    def one_short(self, history: list[dict[str, Any]]) -> bool:
        """The next evaluation at spec would reach the stop."""
        return self.after > 0 and self.streak(history) >= self.after - 1

    def describe(self, tests: int | None = None) -> str:
        """The rule in words, with the count of ``tests`` it needs where given."""
        if not self.after:
            return "off: the run trains to its budget"
        need = f"{self.needed(tests)} of {tests}" if tests else f"{self.share:.0%}"
        return f"{self.after} in a row at >= {need} on validation"


class EvaluationLog:
    """The periodic evaluations of one run directory: ``evaluations.json``, the best so far and the stop.

    A resumed run starts from the file it finds, so its best and its streak carry on: a run
    resumed after its stop stops again at its next evaluation at spec.
    """

    def __init__(self, cfg: Any, run_dir: Path, t_start: float, prefix: str = "") -> None:
        self.cfg, self.run_dir, self.t_start, self.prefix = cfg, Path(run_dir), t_start, prefix
        self.rule = StopRule(cfg.stop_after, cfg.stop_share)
        path = self.run_dir / "evaluations.json"
        self.history: list[dict[str, Any]] = json.loads(path.read_text()) if path.exists() else []
        self.best: tuple[int, float] | None = max(map(selection_score, self.history), default=None)
        #: the run has reached its stop at spec in this process
        self.stopped = False

    @property
    def may_stop_next(self) -> bool:
        """The run has stopped, or its next evaluation may stop it."""
        return self.stopped or self.rule.one_short(self.history)

    def evaluate(self, policy: Any, steps: int) -> tuple[dict[str, Any], bool]:
        """Score ``policy`` at ``steps``, record it; returns the entry and whether it is the best so far."""
        s, lab, val = score_policy(policy, self.cfg)
        return self.record(evaluation_entry(steps, self.t_start, s, lab, val, self.cfg.select_on))

    def record(self, entry: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        """Append a scored ``entry``: mark it at spec or not, and with the stop where it is reached."""
        entry["at_spec"] = self.rule.at_spec(entry)
        self.history.append(entry)
        if self.rule.reached(self.history):
            entry["stopped"] = f"at spec, {self.rule.describe(entry.get('validation', entry)['tests'])}"
            self.stopped = True
        atomic_write_text(self.run_dir / "evaluations.json", json.dumps(self.history, indent=1))
        score = selection_score(entry)
        better = self.best is None or score > self.best
        if better:
            self.best = score
        print(evaluation_line(entry, better, self.prefix), file=sys.stderr, flush=True)
        if "stopped" in entry:
            print(stop_line(entry, self.prefix), file=sys.stderr, flush=True)
        return entry, better


def stop_of(run_dir: Path) -> dict[str, Any] | None:
    """Where and why a run stopped at spec (``timesteps``, ``wall_s``, ``reason``), or None: it ran to its budget."""
    path = Path(run_dir) / "evaluations.json"
    history = json.loads(path.read_text()) if path.exists() else []
    last = history[-1] if history else {}
    if "stopped" not in last:
        return None
    return {"timesteps": last["timesteps"], "wall_s": last["wall_s"], "reason": last["stopped"]}
