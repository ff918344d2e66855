"""What the loop keeps of each controller's episodes: the simulated ``lab_square`` as a trace, and a simulated
card's run scored from the card's own record of its true yaw (not from what the program read)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["save_series", "true_yaw_score"]


def save_series(card: Any, path: Path) -> None:
    """A scored episode's series as a trace CSV (t, voltage, yaw, reference), for the report's figure."""
    from halfquad_gym.traces import Trace, save_csv

    s = card.series
    save_csv(Trace(s["t"], s["voltage"][-1], s["yaw"][-1], None, s["reference"][-1]), path)


def true_yaw_score(csv: Path, card_log: Path, params: Any, name: str) -> dict[str, Any]:
    """A simulated card's run scored from the card's true yaw, not from what the program read."""
    import numpy as np

    from halfquad_gym.benchmark import RunSettings, score_recording
    from halfquad_gym.hardware.card_record import episode_truth
    from halfquad_gym.traces import load_csv

    tr = load_csv(csv)
    truth = episode_truth(json.loads(card_log.read_text()), tr.voltage[:-1])
    ref = tr.reference if tr.reference is not None else [math.nan] * tr.t.size
    card = score_recording(
        RunSettings(name, 0, False, True),
        "simulated-card",
        round(float(np.median(np.diff(tr.t))), 9),
        ref,
        truth["yaw"],
        tr.voltage,
        float(ref[0]),
        params,
    )
    (rec,) = card.records
    return {"passed": bool(rec["passed"]), "metrics": rec}
