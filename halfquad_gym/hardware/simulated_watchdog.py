"""The watchdog of :class:`~halfquad_gym.hardware.SimulatedHIL`, as Quanser's wrapper has it.

The expiration states of the analog, digital and "other" outputs; start, reload, stop,
clear and the expired flag, on the card's clock.  When the host does not reload it
within its timeout, the card sets its outputs to their expiration states itself.
"""

from __future__ import annotations

from typing import Any

from .wrapper_rules import ERR_EXPIRED, ERR_INVALID, SimulatedHILError, check_buffer, check_channels

__all__ = ["SimulatedWatchdog"]


class SimulatedWatchdog:
    """The watchdog's calls of the HIL API (a mixin of :class:`~halfquad_gym.hardware.SimulatedHIL`)."""

    watchdog: dict[str, Any]
    map: Any  # the card's description (channels)
    _wd_analog: dict[int, float]
    _wd_digital: dict[int, int]
    _wd_other: dict[int, float]

    def _require_open(self) -> None:
        raise NotImplementedError

    def _catch_up(self) -> None:
        raise NotImplementedError

    def _event(self, name: str, **detail: Any) -> None:
        raise NotImplementedError

    def now(self) -> float:
        raise NotImplementedError

    def _expiration(
        self, what: str, channels: Any, num_channels: int, values: Any, name: str, dtype: str, outputs: Any
    ) -> tuple[list[int], Any]:
        """The checked channels and values of a ``watchdog_set_*_expiration_state`` call."""
        self._require_open()
        chs = check_channels(f"{what} output channels", channels, num_channels, outputs)
        return chs, check_buffer(name, values, dtype, num_channels)

    def watchdog_set_analog_expiration_state(self, channels: Any, num_channels: int, voltages: Any) -> None:
        """Analog outputs (float64, V) the card sets when the watchdog expires."""
        chs, vals = self._expiration(
            "analog", channels, num_channels, voltages, "voltages", "float64", self.map.analog_outputs
        )
        self._wd_analog = {c: float(v) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_analog_expiration_state", values=dict(self._wd_analog))

    def watchdog_set_digital_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """Digital outputs the card sets when the watchdog expires (``DigitalState`` values, int32)."""
        chs, vals = self._expiration(
            "digital", channels, num_channels, states, "states", "int32", self.map.digital_outputs
        )
        if any(int(v) not in (0, 1, 2, 3) for v in vals[:num_channels]):
            raise SimulatedHILError(ERR_INVALID, "digital expiration states are DigitalState values 0 to 3")
        self._wd_digital = {c: int(v == 1) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_digital_expiration_state", values=dict(self._wd_digital))

    def watchdog_set_other_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """'Other' outputs (float64; the LED) the card sets when the watchdog expires."""
        chs, vals = self._expiration(
            "other", channels, num_channels, states, "states", "float64", self.map.other_outputs
        )
        self._wd_other = {c: float(v) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_other_expiration_state", values=dict(self._wd_other))

    def watchdog_start(self, timeout: float) -> None:
        """Arm the watchdog: it expires ``timeout`` s after the last reload."""
        self._require_open()
        self._catch_up()
        if self.watchdog["expired"]:
            raise SimulatedHILError(ERR_EXPIRED, "the watchdog has expired: call watchdog_clear() before starting it")
        wd = self.watchdog
        wd.update(armed=True, timeout=float(timeout), last_reload=self.now(), expired=False)
        self._event(
            "watchdog_start",
            timeout=float(timeout),
            analog=dict(self._wd_analog),
            digital=dict(self._wd_digital),
            other=dict(self._wd_other),
        )

    def watchdog_reload(self) -> bool:
        """Reload the watchdog; ``False`` if it had already expired (or is not running)."""
        self._require_open()
        self._catch_up()
        wd = self.watchdog
        if wd["expired"] or not wd["armed"]:
            return False
        now = self.now()
        wd["max_reload_gap"] = max(wd["max_reload_gap"], now - wd["last_reload"])
        wd["last_reload"] = now
        wd["reloads"] += 1
        return True

    def watchdog_stop(self) -> None:
        """Disarm the watchdog (an expiry stays until :meth:`watchdog_clear`)."""
        self._require_open()
        self._catch_up()
        self.watchdog["armed"] = False
        self._event("watchdog_stop")

    def watchdog_clear(self) -> None:
        """Clear an expiry so the outputs can be written again (they stay at their expiration states)."""
        self._require_open()
        self.watchdog["expired"] = False
        self._event("watchdog_clear")

    def watchdog_is_expired(self) -> bool:
        """Whether the watchdog has expired (and not been cleared)."""
        self._require_open()
        self._catch_up()
        return bool(self.watchdog["expired"])

    # -- closing and the record -----------------------------------------------------
