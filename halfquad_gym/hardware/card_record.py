"""The record a simulated card keeps of itself: every write with its card time, the calls' events, and per
sample the voltage the motors saw and the true yaw; its JSON form is ``--card-log``."""

from __future__ import annotations

import array
import json
import os
from typing import Any

from ..fileio import atomic_write_text
from ..params import AeroParams

__all__ = ["CardRecord", "episode_truth"]


class CardRecord:
    """The record part of :class:`~halfquad_gym.hardware.SimulatedHIL` (a mixin): what it keeps and how it is read.

    Compact (array) records: a long run holds no per-write Python objects for the GC to scan.
    """

    card_type: str
    card_identifier: str
    closed: bool
    analog: dict[int, float]
    digital: dict[int, int]
    other: dict[int, float]
    watchdog: dict[str, Any]
    params: AeroParams
    _task: dict[str, Any] | None

    def _start_record(self) -> None:
        self.writes: dict[str, array.array] = {k: array.array("d") for k in ("analog", "digital", "other")}
        self.events: list[dict[str, Any]] = []
        self.samples: dict[str, array.array] = {k: array.array("d") for k in ("t", "voltage", "yaw")}

    def _motor_voltage(self) -> float:
        raise NotImplementedError  # the card's

    def record(self) -> dict[str, Any]:
        """The card's true record: outputs now, writes, events, watchdog, samples."""
        return {
            "card": self.card_type,
            "board": self.card_identifier,
            "closed": self.closed,
            "analog": {str(k): v for k, v in self.analog.items()},
            "digital": {str(k): v for k, v in self.digital.items()},
            "other": {str(k): v for k, v in self.other.items()},
            "motor_voltage": self._motor_voltage(),
            "task": None if self._task is None else {"running": self._task["running"]},
            "watchdog": dict(self.watchdog),
            "writes": {k: self.write_rows(k) for k in self.writes},
            "events": self.events,
            "samples": {k: v.tolist() for k, v in self.samples.items()},
            "params": self.params.to_dict(),
        }

    def write_rows(self, kind: str = "analog") -> list[dict[str, Any]]:
        """Every ``analog``, ``digital`` or ``other`` write: ``{"t", "channels", "values"}``, in order."""
        flat, rows, i = self.writes[kind], [], 0
        while i < len(flat):
            n = int(flat[i + 1])
            pairs = flat[i + 2 : i + 2 + 2 * n]
            rows.append({"t": flat[i], "channels": [int(c) for c in pairs[0::2]], "values": list(pairs[1::2])})
            i += 2 + 2 * n
        return rows

    def save_record(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`record` as JSON, atomically."""
        atomic_write_text(path, json.dumps(self.record(), default=float))


def episode_truth(record: dict[str, Any], voltages: Any, motors: tuple[int, int] = (0, 1)) -> dict[str, Any]:
    """Where an episode's periods fell in a simulated card's record, and the card's true yaw at each.

    ``voltages`` are the episode's commands, one a period, in order (a run's CSV: its last
    sample holds no new one).  The card wrote ``(-u, +u)`` to ``motors`` for each; the
    episode is the one run of writes that equals them, and its sample ``k`` is the card's
    state at the write of command ``k`` (the host reads, then writes).  This holds in real
    time as on a virtual clock, where a late host holds a voltage longer than a period.

    Returns
    -------
    dict
        ``t`` (card time of each period's write, and one period after the last, s: one entry a
        sample of the episode), ``yaw`` (the true yaw there, rad) and
        ``start`` (the index of the episode's first write among the card's analog writes).
    """
    import numpy as np

    v = np.asarray(voltages, dtype=float)
    rows = [w for w in record["writes"]["analog"] if list(w["channels"]) == list(motors)]
    sent = np.array([0.5 * (w["values"][1] - w["values"][0]) for w in rows])
    times = np.array([w["t"] for w in rows])
    if v.size == 0 or sent.size < v.size:
        raise ValueError(f"the card record holds {sent.size} motor writes; the episode has {v.size} commands")
    hits = [
        i for i in np.flatnonzero(sent == v[0]) if i + v.size <= sent.size and np.array_equal(sent[i : i + v.size], v)
    ]
    if len(hits) != 1:
        raise ValueError(f"the episode's {v.size} commands appear {len(hits)} times in the card's writes; need once")
    start = int(hits[0])
    t = times[start : start + v.size]
    if v.size > 1:  # the sample after the last command: one period on
        t = np.append(t, t[-1] + float(np.median(np.diff(t))))
    st, sy = np.asarray(record["samples"]["t"]), np.asarray(record["samples"]["yaw"])
    # the card's state at a write: its last sample at or before the write's time (the twin steps 2 ms at a time)
    idx = np.searchsorted(st, t + 1e-12, side="right") - 1
    return {"t": t, "yaw": sy[np.clip(idx, 0, sy.size - 1)], "start": start}
