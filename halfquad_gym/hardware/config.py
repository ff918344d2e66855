"""The wiring and the limits of a hardware run: :class:`HardwareConfig`, the Aero 2's channel map, the QLabs board."""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..deprecation import renamed
from ..fileio import atomic_write_text, read_json, user_dir

#: how to get Quanser's HIL API, for the error raised when it is missing
HIL_INSTALL = (
    "Quanser's Python HIL API (the 'quanser' package, quanser.hardware) is not installed. It is not on PyPI: "
    "it ships with the Quanser SDK (or QUARC). Install the Quanser SDK for your OS from Quanser "
    "(https://docs.quanser.com/quanser-sdk/), then install its Python packages with pip from the SDK's "
    "python folder as its documentation describes, and check with: python -c 'import quanser.hardware'. "
    "To try the commands without a device, add --simulated-card (halfquad_gym.hardware.SimulatedHIL)."
)

#: the largest voltage the Aero's amplifiers take, V
AMPLIFIER_LIMIT = 24.0
#: the motors' armature resistance, ohm (Aero 2 user manual)
ARMATURE_OHMS = 8.4

# The Aero 2's channel map, as Quanser's PAL driver (pal/products/aero2.py) and QUARC's
# models name it.  Encoders: 0 and 1 the motors, 2 pitch, 3 yaw.
#: 'other' inputs of the gyro, "x, y, z" in rad/s (no Quanser code says which is yaw)
GYRO_CHANNELS = (3000, 3001, 3002)
#: 'other' inputs of the accelerometer, m/s^2
ACCEL_CHANNELS = (4000, 4001, 4002)
#: 'other' inputs of the encoder velocities, counts/s: motor 0, motor 1, pitch, yaw
VELOCITY_CHANNELS = (14000, 14001, 14002, 14003)
#: the yaw encoder's velocity, counts/s: where Quanser's driver reads the yaw rate
YAW_VELOCITY_CHANNEL = 14003
#: 'other' outputs of the LED, red, green and blue (0 to 1)
LED_CHANNELS = (11000, 11001, 11002)
#: LED colours, as in QUARC's models: green while running, red when stopped, blue after a watchdog expiry
LED_RUNNING, LED_STOPPED, LED_EXPIRED = (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class CardDescription:
    """One Quanser device as its HIL card shows it: the card type and the channel map.

    One per device in :data:`CARDS`; :class:`HardwareConfig`'s defaults, the simulated card's
    channels and the command line's ``--card`` choices all read them.  A new device is one
    more entry.
    """

    device: str  # what a user calls it
    card_type: str  # HIL(card_type, ...)
    analog_outputs: tuple[int, int] = (0, 1)  # the motors' voltages
    digital_outputs: tuple[int, int] = (0, 1)  # the amplifiers' enables
    encoders: tuple[int, ...] = (0, 1, 2, 3)  # motor 0, motor 1, pitch, yaw
    yaw_encoder: int = 3
    yaw_counts_per_rev: int = 4096
    gyro: tuple[int, ...] = GYRO_CHANNELS
    accelerometer: tuple[int, ...] = ACCEL_CHANNELS
    velocities: tuple[int, ...] = VELOCITY_CHANNELS
    yaw_velocity: int = YAW_VELOCITY_CHANNEL
    led: tuple[int, int, int] | None = LED_CHANNELS
    #: whether Quanser Interactive Labs has a virtual one (reached at ``N@tcpip://host:port``)
    qlabs_twin: bool = False

    @property
    def other_inputs(self) -> tuple[int, ...]:
        return (*self.gyro, *self.accelerometer, *self.velocities)

    @property
    def other_outputs(self) -> tuple[int, ...]:
        return self.led or ()


#: the devices by name; both Aeros share one channel map (Quanser's HIL API documentation), and QLabs has an
#: Aero 2 only
CARDS = {
    "aero2": CardDescription("Aero 2", "quanser_aero2_usb", qlabs_twin=True),
    "aero1": CardDescription("Aero 1", "quanser_aero_usb"),
}
#: the device the defaults describe
AERO2 = CARDS["aero2"]


def card_description(card_type: str) -> CardDescription:
    """The :class:`CardDescription` of a HIL card type; ``ValueError`` names the known ones."""
    for c in CARDS.values():
        if c.card_type == card_type:
            return c
    raise ValueError(f"unknown card type {card_type!r}; known: {card_types()}")


def card_types() -> str:
    """The known card types with their devices: ``"quanser_aero2_usb (Aero 2), quanser_aero_usb (Aero 1)"``."""
    return ", ".join(f"{c.card_type} ({c.device})" for c in CARDS.values())


#: the TCP port of the QLabs virtual Aero 2 (Quanser's PAL driver; one student guide uses 18930)
QLABS_PORT = 18950
#: ``HardwareConfig.rate_source`` values
RATE_SOURCES = ("encoder_velocity", "gyro")
#: ``HardwareConfig.buffer_overflow`` values: auto is error on a device and wait on the virtual twin
OVERFLOW_MODES = ("auto", "error", "wait", "overwrite")


def qlabs_board(board: str = "0", port: int = QLABS_PORT, host: str = "localhost") -> str:
    """The card identifier of the QLabs virtual Aero 2: ``"0@tcpip://localhost:18950"``."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        raise ValueError(f"QLabs port={port!r} is invalid; allowed: an integer in [1, 65535] (QLabs: {QLABS_PORT})")
    return f"{board}@tcpip://{host}:{port}"


def _field(default: Any, doc: str) -> Any:
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class HardwareConfig:
    """Wiring, limits and timing of one Aero; the defaults are the Aero 2 as a half-quadrotor.

    Every field can be changed (``dataclasses.replace`` or keyword arguments); invalid
    values raise ``ValueError`` naming the field and what is allowed.  The Aero 1 uses
    ``card="quanser_aero_usb"``.
    """

    card: str = _field(AERO2.card_type, "HIL card type, one of CARDS' (Aero 1: quanser_aero_usb)")
    board: str = _field("0", "card identifier")
    motor_channels: tuple[int, int] = _field(AERO2.analog_outputs, "analog outputs of the two motors")
    motor_signs: tuple[float, float] = _field((-1.0, 1.0), "each motor's voltage is sign * u")
    enable_channels: tuple[int, int] = _field(AERO2.digital_outputs, "digital outputs enabling the two amplifiers")
    encoder_channel: int = _field(AERO2.yaw_encoder, "encoder input of the yaw")
    counts_per_rev: int = _field(AERO2.yaw_counts_per_rev, "yaw encoder counts per revolution (quadrature)")
    encoder_sign: float = _field(1.0, "+1 when the counts increase with positive yaw")
    rate_source: str = _field(
        "encoder_velocity",
        "where the yaw rate comes from: encoder_velocity (other input velocity_channel, counts/s, as Quanser's "
        "driver) or gyro (gyro_channel, rad/s); halfquad check --hardware finds the gyro axis",
    )
    velocity_channel: int = _field(AERO2.yaw_velocity, "'other' input of the yaw encoder's velocity, counts/s")
    gyro_channel: int = _field(AERO2.gyro[2], "'other' input of the gyro axis that is yaw, rad/s (one of 3000 to 3002)")
    gyro_sign: float = _field(1.0, "+1 when the gyro reads positive yaw rates as positive")
    led_channels: tuple[int, int, int] | None = _field(AERO2.led, "'other' outputs of the LED, R G B (None: none)")
    buffer_overflow: str = _field(
        "auto", "reader task overflow mode: auto (error on a device, wait on the QLabs twin), error, wait, overwrite"
    )
    voltage_limit: float = _field(24.0, "largest |u| written, V, in (0, 24]")
    sample_rate: float = _field(500.0, "reader task rate on the hardware clock, Hz (1/dt: one sample a period)")
    watchdog_timeout: float = _field(0.1, "watchdog timeout, s, in (0, 0.1]")
    max_rate_deg: float = _field(400.0, "trip when |yaw rate| exceeds this, deg/s")
    max_reversals: int = _field(
        3,
        "trip when the voltage reverses this many times within reversal_window between writes of at least "
        "reversal_fraction of voltage_limit (a policy banging between the limits; 0 turns the stop off)",
    )
    reversal_fraction: float = _field(0.9, "a write counts for max_reversals at this fraction of voltage_limit or more")
    reversal_window: float = _field(3.0, "the window of max_reversals, s")
    disagreement_deg: float = _field(30.0, "encoder and gyro rates disagree beyond this, deg/s ...")
    disagreement_time: float = _field(0.25, "... for longer than this, s, to trip")
    deadline_fraction: float = _field(
        0.5, "a period is late when its voltage comes this fraction of dt after its sample"
    )
    max_missed_fraction: float = _field(0.1, "trip when more than this fraction of an episode's periods are late")
    min_periods: int = _field(50, "periods before the late-period trip can act")
    still_rate_deg: float = _field(2.0, "the yaw is still below this rate, deg/s ...")
    still_time: float = _field(0.5, "... held for this long, s")
    settle_timeout: float = _field(20.0, "reset: longest wait for the yaw to come to rest, s")
    homing_tolerance_deg: float = _field(0.5, "reset: homing ends within this of the initial yaw, deg")
    homing_voltage: float = _field(12.0, "reset: largest |u| of the homing controller, V")
    homing_timeout: float = _field(20.0, "reset: longest homing, s")
    trip_log: str | None = _field(
        "auto", "where a safety trip writes its last samples ('auto': trips/ in the user folder; None: nowhere)"
    )

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"HardwareConfig.{name}={getattr(self, name)!r} is invalid; allowed: {allowed}")

        for name in ("card", "board"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise bad(name, "a non-empty string")
        for name in ("motor_channels", "enable_channels"):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 2 and all(_is_channel(c) for c in v) and v[0] != v[1]):
                raise bad(name, "two different non-negative integer channels")
        for name in ("encoder_channel", "gyro_channel", "velocity_channel"):
            if not _is_channel(getattr(self, name)):
                raise bad(name, "a non-negative integer channel")
        if self.rate_source not in RATE_SOURCES:
            raise bad("rate_source", " or ".join(RATE_SOURCES))
        if self.buffer_overflow not in OVERFLOW_MODES:
            raise bad("buffer_overflow", ", ".join(OVERFLOW_MODES))
        if self.buffer_overflow == "wait" and not self.is_virtual:
            raise bad("buffer_overflow", "auto, error or overwrite on a device ('wait' is for the QLabs twin only)")
        leds = self.led_channels
        if leds is not None and not (
            isinstance(leds, tuple) and len(leds) == 3 and all(_is_channel(c) for c in leds) and len(set(leds)) == 3
        ):
            raise bad("led_channels", "three different non-negative integer channels, or None")
        if not (isinstance(self.motor_signs, tuple) and len(self.motor_signs) == 2):
            raise bad("motor_signs", "two signs, each +1.0 or -1.0")
        for name, v in (
            ("motor_signs", self.motor_signs[0]),
            ("motor_signs", self.motor_signs[1]),
            ("encoder_sign", self.encoder_sign),
            ("gyro_sign", self.gyro_sign),
        ):
            if v not in (1.0, -1.0):
                raise bad(name, "+1.0 or -1.0")
        if isinstance(self.counts_per_rev, bool) or not isinstance(self.counts_per_rev, int) or self.counts_per_rev < 4:
            raise bad("counts_per_rev", "an integer >= 4")
        if not (0.0 < self.voltage_limit <= AMPLIFIER_LIMIT):
            raise bad("voltage_limit", f"(0, {AMPLIFIER_LIMIT:g}] V")
        if not (0.0 < self.homing_voltage <= AMPLIFIER_LIMIT):
            raise bad("homing_voltage", f"(0, {AMPLIFIER_LIMIT:g}] V")
        if not (10.0 <= self.sample_rate <= 1000.0):
            raise bad("sample_rate", "[10, 1000] Hz")
        if not (0.0 < self.watchdog_timeout <= 0.1):
            raise bad("watchdog_timeout", "(0, 0.1] s")
        for name in (
            "max_rate_deg",
            "disagreement_deg",
            "disagreement_time",
            "still_rate_deg",
            "still_time",
            "settle_timeout",
            "homing_tolerance_deg",
            "homing_timeout",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 < v < math.inf):
                raise bad(name, "a positive finite number")
        if not (0.0 < self.deadline_fraction <= 1.0):
            raise bad("deadline_fraction", "(0, 1]")
        if not (0.0 <= self.max_missed_fraction < 1.0):
            raise bad("max_missed_fraction", "[0, 1)")
        if isinstance(self.max_reversals, bool) or not isinstance(self.max_reversals, int) or self.max_reversals < 0:
            raise bad("max_reversals", "a non-negative integer (0: no banging stop)")
        if not (0.0 < self.reversal_fraction <= 1.0):
            raise bad("reversal_fraction", "(0, 1]")
        if isinstance(self.reversal_window, bool) or not (0.0 < self.reversal_window < math.inf):
            raise bad("reversal_window", "a positive finite time, s")
        if isinstance(self.min_periods, bool) or not isinstance(self.min_periods, int) or self.min_periods < 1:
            raise bad("min_periods", "a positive integer")
        if self.trip_log is not None and not (isinstance(self.trip_log, str) and self.trip_log):
            raise bad("trip_log", "'auto', a file path or None")

    def trip_log_path(self, when: float) -> Path | None:
        """The file a safety trip at time ``when`` (s since the epoch) writes, or None.

        ``trip_log="auto"`` is ``trips/trip-<date>-<time>.csv`` in the user folder
        (:func:`~halfquad_gym.fileio.user_dir`), one file per trip; any other string is
        that path.
        """
        if self.trip_log is None:
            return None
        if self.trip_log == "auto":
            return user_dir() / "trips" / time.strftime("trip-%Y%m%d-%H%M%S.csv", time.localtime(when))
        return Path(self.trip_log)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Each field's meaning, for help texts."""
        return {f.name: f.metadata["doc"] for f in fields(cls)}

    @property
    def is_virtual(self) -> bool:
        """True for a card reached over TCP/IP: the QLabs virtual Aero 2 (``0@tcpip://localhost:18950``)."""
        return "@tcpip://" in self.board

    @property
    def overflow_mode(self) -> str:
        """Deprecated name of :attr:`resolved_buffer_overflow`; it goes in the next release."""
        return renamed("HardwareConfig.overflow_mode", "resolved_buffer_overflow", self.resolved_buffer_overflow)

    @property
    def resolved_buffer_overflow(self) -> str:
        """The reader task's buffer overflow mode that :attr:`buffer_overflow` resolves to: ``auto`` is ``error``
        on a device and ``wait`` on the QLabs twin.

        An error on a device makes a late host visible instead of silently dropping
        samples (QUARC's choice); the virtual twin waits for the host, as Quanser's
        PAL driver sets it.
        """
        if self.buffer_overflow != "auto":
            return self.buffer_overflow
        return "wait" if self.is_virtual else "error"

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON values (tuples as lists)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "HardwareConfig") -> HardwareConfig:
        """Build from :meth:`to_dict`'s mapping; unknown keys and bad values raise ``ValueError``."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a JSON object of HardwareConfig fields, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{where}: unknown HardwareConfig field(s) {unknown}; valid fields: {sorted(names)}")
        values: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        try:
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None

    def save(self, path: str | os.PathLike[str], check: dict[str, Any] | None = None) -> None:
        """Write the configuration as JSON (``aero.json``), atomically; ``check`` is the wiring check's report."""
        doc: dict[str, Any] = {"format": CONFIG_FORMAT, "config": self.to_dict()}
        if check is not None:
            doc["check"] = check
        atomic_write_text(path, json.dumps(doc, indent=2, default=float) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> HardwareConfig:
        """Read a configuration written by :meth:`save` (e.g. by ``halfquad check --hardware``)."""
        p = os.fspath(path)
        data: Any = read_json(p, "hardware config file")
        if not isinstance(data, dict) or data.get("format") != CONFIG_FORMAT or "config" not in data:
            raise ValueError(
                f"{p}: not a hardware config; expected a JSON object with format {CONFIG_FORMAT!r} and 'config' "
                "(written by halfquad check --hardware)"
            )
        return cls.from_dict(data["config"], where=p)


#: the ``format`` tag of a hardware config file
CONFIG_FORMAT = "halfquad-hardware-config-1"


def default_config_path(simulated: bool = False, qlabs: bool = False) -> Path:
    """Where ``halfquad check --hardware`` keeps the device config that every ``--hardware`` command reads.

    ``aero.json`` in the user folder (:func:`~halfquad_gym.fileio.user_dir`) for a device;
    the simulated card's check (``--simulated-card``) keeps ``simulated-aero.json`` beside
    it and the QLabs twin's (``--card qlabs``) ``qlabs-aero.json``, so that neither ever
    replaces a real Aero's, nor sends a device command to the twin.
    """
    if simulated:
        return user_dir() / "simulated-aero.json"
    return user_dir() / ("qlabs-aero.json" if qlabs else "aero.json")


def _is_channel(c: Any) -> bool:
    return bool(isinstance(c, (int, np.integer)) and not isinstance(c, bool) and c >= 0)


def channels(*chs: int) -> np.ndarray:
    """Channel numbers as the uint32 array that Quanser's HIL calls take."""
    return np.array(chs, dtype=np.uint32)
