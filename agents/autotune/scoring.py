"""What the loop keeps of each controller's episodes: the simulated ``lab_square`` as a trace, and a trace scored
as :func:`~halfquad_gym.benchmark.run_episode` scores an episode: on what the program read, or on a simulated
card's own record of its true yaw."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_series", "score_trace", "true_yaw_score"]


def save_series(card: Any, path: Path) -> None:
    """A scored episode's series as a trace CSV (t, voltage, yaw, reference), for the report's figure."""
    from halfquad_gym.traces import Trace, save_csv

    s = card.series
    save_csv(Trace(s["t"], s["voltage"][-1], s["yaw"][-1], None, s["reference"][-1]), path)


def score_trace(trace: Any, params: Any, name: str, where: str, yaw: Any = None) -> Any:
    """The scorecard of a recorded episode (a :class:`~halfquad_gym.traces.Trace` with its reference), on its own
    yaw or on ``yaw`` given beside it, with its series (:func:`~halfquad_gym.benchmark.score_recording`)."""
    from halfquad_gym.benchmark import RunSettings, score_recording

    if trace.reference is None:
        raise ValueError("the trace has no reference column to score against")
    dt = round(float(np.median(np.diff(trace.t))), 9)
    y = trace.yaw if yaw is None else yaw
    ref = trace.reference
    return score_recording(RunSettings(name, 0, True, True), where, dt, ref, y, trace.voltage, float(ref[0]), params)


def true_yaw_score(csv: Path, card_log: Path, params: Any, name: str) -> dict[str, Any]:
    """A simulated card's run scored from the card's true yaw, not from what the program read."""
    from halfquad_gym.hardware.card_record import episode_truth
    from halfquad_gym.traces import load_csv

    tr = load_csv(csv)
    truth = episode_truth(json.loads(card_log.read_text()), tr.voltage[:-1])
    (rec,) = score_trace(tr, params, name, "simulated-card", truth["yaw"]).records
    return {"passed": bool(rec["passed"]), "metrics": rec}
