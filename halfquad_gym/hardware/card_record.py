"""The record a simulated card keeps of itself: every write with its card time, the calls' events, and per
sample the voltage the motors saw and the true yaw; its JSON form is ``--card-log``."""

from __future__ import annotations

import array
import json
import os
from typing import Any

from ..fileio import atomic_write_text
from ..params import AeroParams

__all__ = ["CardRecord"]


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
