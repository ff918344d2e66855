"""The real Aero behind the plant seam: Quanser's HIL API, and a simulated card for tests.

:class:`HardwarePlant` drives a Quanser Aero (2, or 1) in its half-quadrotor
configuration through Quanser's Python HIL API (``quanser.hardware``, shipped with the
Quanser SDK, not on the package registry; imported only when a real card is opened).
It implements :class:`~halfquad_gym.plant.Plant`, so :class:`~halfquad_gym.env.HalfQuadYawEnv`
and everything above it (the baselines, trained agents, the benchmark) run on the
device unchanged.  :class:`HalfQuadYawHardwareEnv` (``HalfQuadYawHardware-v1``) is the
same task with the device's reset: wait until still, then home to the episode's
initial yaw.

The loop
--------
A reader task samples the yaw encoder and the gyro at ``HardwareConfig.sample_rate``
(500 Hz) on the card's hardware clock; ``task_read`` blocks until the next sample, so
the card paces the loop.  One control period ``dt`` is ``dt * sample_rate`` samples
(10 at the default 50 Hz): :meth:`HardwarePlant.apply` writes the voltage, then reads
the period's samples, reloading the watchdog and checking the safety limits at every
sample.  The observation after ``apply`` is the last sample of the period, as in the
simulator (voltage held over ``[t_k, t_k+1)``, sensors read at ``t_k+1``).  With
``sample_rate = 1 / dt`` the task runs at the control rate: one sample, one check and
one watchdog reload a period.

Safety
------
* The watchdog is armed at every (re)start: on expiry the card itself sets the motor
  outputs to 0 V and the amplifier enables to 0; the timeout is at most 0.1 s and the
  watchdog is reloaded at every sample.  A hard kill of the process is left to it.
* On every exit path (``close()``, normal completion, an exception anywhere in the
  loop, the policy's included, Ctrl-C and SIGTERM, interpreter exit) the plant writes
  0 V, disables the amplifiers, stops and deletes the task, stops the watchdog and
  closes the card.  SIGTERM is turned into ``SystemExit(143)`` while a plant is open
  (unless the program installed its own handler), so ``finally`` blocks run.
* Safety trips write 0 V, disable the amplifiers, write the last samples to
  ``HardwareConfig.trip_log`` and raise :class:`SafetyTrip`: the yaw rate beyond
  ``max_rate_deg`` (400 deg/s), the encoder and the gyro disagreeing for longer than
  ``disagreement_time``, or more than ``max_missed_fraction`` of the periods late.
* Timing is measured: each period's lateness (from the sample it answers to the write
  of its voltage), ``info["missed_deadlines"]`` and :meth:`HardwarePlant.summary`.

The simulated card
------------------
:class:`SimulatedHIL` implements exactly the HIL calls this module uses, over the
project's simulator with any :class:`~halfquad_gym.params.AeroParams`, in real time or
on a virtual clock (``task_read`` returns at once and time advances one sample per
read).  It keeps the card's true record (every write, the watchdog's state and expiry,
the voltage the motors saw at every sample), so tests can check every exit path.
"""

from __future__ import annotations

import array
import atexit
import collections
import csv
import io
import json
import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Collection
from dataclasses import dataclass, field, fields, replace
from typing import Any, Unpack

import numpy as np

from .env import HalfQuadYawEnv
from .fileio import atomic_write_text, read_json
from .params import AeroParams, Profile, get_profile, validate_dt
from .plant import SimulatedPlant
from .task import INTEGRAL_BOUND, OBS, OBS_NAMES, EnvKwargs, setpoint_moved

__all__ = [
    "HardwareConfig",
    "HardwarePlant",
    "HalfQuadYawHardwareEnv",
    "SimulatedHIL",
    "SimulatedHILError",
    "HomingServo",
    "HardwareUnavailable",
    "SafetyTrip",
    "WatchdogExpired",
    "HomingError",
    "HIL_INSTALL",
    "open_card",
    "card_error_text",
    "qlabs_board",
    "GYRO_CHANNELS",
    "YAW_VELOCITY_CHANNEL",
    "LED_CHANNELS",
    "QLABS_PORT",
]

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


class HardwareUnavailable(RuntimeError):
    """Quanser's HIL API is not installed (see :data:`HIL_INSTALL`)."""


class SafetyTrip(RuntimeError):
    """A safety limit tripped: the outputs are at 0 V, the amplifiers off, the log on disk."""


class WatchdogExpired(SafetyTrip):
    """The host did not reload the watchdog in time: the card set 0 V and the amplifiers off itself."""


class HomingError(RuntimeError):
    """The reset could not bring the yaw to rest at the episode's initial yaw in time."""


def card_error_text(exc: BaseException) -> str:
    """A card error as a person reads it: Quanser's message with its code.

    Quanser's ``HILError`` prints only its code (``str(exc) == "-111"``); its message
    comes from ``get_error_message()``.  Any other exception is its type and text.
    """
    code = getattr(exc, "error_code", None)
    get_message = getattr(exc, "get_error_message", None)
    if code is not None and callable(get_message):
        try:
            message = str(get_message())
        except Exception:  # the message lookup itself failed (a card that is gone)
            message = "no message available"
        return f"{type(exc).__name__} {code}: {message}"
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _field(default: Any, doc: str) -> Any:
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class HardwareConfig:
    """Wiring, limits and timing of one Aero; the defaults are the Aero 2 as a half-quadrotor.

    Every field can be changed (``dataclasses.replace`` or keyword arguments); invalid
    values raise ``ValueError`` naming the field and what is allowed.  The Aero 1 uses
    ``card="quanser_aero_usb"``.
    """

    card: str = _field("quanser_aero2_usb", "HIL card type (Aero 1: quanser_aero_usb)")
    board: str = _field("0", "card identifier")
    motor_channels: tuple[int, int] = _field((0, 1), "analog outputs of the two motors")
    motor_signs: tuple[float, float] = _field((-1.0, 1.0), "each motor's voltage is sign * u")
    enable_channels: tuple[int, int] = _field((0, 1), "digital outputs enabling the two amplifiers")
    encoder_channel: int = _field(3, "encoder input of the yaw")
    counts_per_rev: int = _field(4096, "yaw encoder counts per revolution (quadrature)")
    encoder_sign: float = _field(1.0, "+1 when the counts increase with positive yaw")
    rate_source: str = _field(
        "encoder_velocity",
        "where the yaw rate comes from: encoder_velocity (other input velocity_channel, counts/s, as Quanser's "
        "driver) or gyro (gyro_channel, rad/s); halfquad check --hardware finds the gyro axis",
    )
    velocity_channel: int = _field(YAW_VELOCITY_CHANNEL, "'other' input of the yaw encoder's velocity, counts/s")
    gyro_channel: int = _field(3002, "'other' input of the gyro axis that is yaw, rad/s (one of 3000 to 3002)")
    gyro_sign: float = _field(1.0, "+1 when the gyro reads positive yaw rates as positive")
    led_channels: tuple[int, int, int] | None = _field(LED_CHANNELS, "'other' outputs of the LED, R G B (None: none)")
    buffer_overflow: str = _field(
        "auto", "reader task overflow mode: auto (error on a device, wait on the QLabs twin), error, wait, overwrite"
    )
    voltage_limit: float = _field(24.0, "largest |u| written, V, in (0, 24]")
    sample_rate: float = _field(500.0, "reader task rate on the hardware clock, Hz (1/dt: one sample a period)")
    watchdog_timeout: float = _field(0.1, "watchdog timeout, s, in (0, 0.1]")
    max_rate_deg: float = _field(400.0, "trip when |yaw rate| exceeds this, deg/s")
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
    trip_log: str | None = _field("halfquad_trip.csv", "where a safety trip writes its last samples (None: nowhere)")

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
        for name, v in (("motor_signs", self.motor_signs[0]), ("motor_signs", self.motor_signs[1]),
                        ("encoder_sign", self.encoder_sign), ("gyro_sign", self.gyro_sign)):  # fmt: skip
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
        for name in ("max_rate_deg", "disagreement_deg", "disagreement_time", "still_rate_deg", "still_time",
                     "settle_timeout", "homing_tolerance_deg", "homing_timeout"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 < v < math.inf):
                raise bad(name, "a positive finite number")
        if not (0.0 < self.deadline_fraction <= 1.0):
            raise bad("deadline_fraction", "(0, 1]")
        if not (0.0 <= self.max_missed_fraction < 1.0):
            raise bad("max_missed_fraction", "[0, 1)")
        if isinstance(self.min_periods, bool) or not isinstance(self.min_periods, int) or self.min_periods < 1:
            raise bad("min_periods", "a positive integer")
        if self.trip_log is not None and not isinstance(self.trip_log, str):
            raise bad("trip_log", "a file path or None")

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
        """The reader task's overflow mode: ``error`` on a device, ``wait`` on the QLabs twin (``auto``).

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


def _is_channel(c: Any) -> bool:
    return bool(isinstance(c, (int, np.integer)) and not isinstance(c, bool) and c >= 0)


def _channels(*chs: int) -> np.ndarray:
    return np.array(chs, dtype=np.uint32)


# ---------------------------------------------------------------------------
# Opening a card
# ---------------------------------------------------------------------------


def _quanser() -> Any:
    """``quanser.hardware``, or :class:`HardwareUnavailable` with the install instructions.

    Two ways to be missing: the package is not installed (``ImportError``), or it is
    but its C runtime (``quanser_runtime``, ``hil``) cannot be loaded, which cffi
    reports as ``OSError``.  Either way no card was opened.
    """
    try:
        import quanser.hardware as qh
    except ImportError:
        raise HardwareUnavailable(HIL_INSTALL) from None
    except OSError as exc:
        raise HardwareUnavailable(
            f"Quanser's Python package is installed, but its C libraries could not be loaded ({exc}). "
            "Install the Quanser SDK itself (it provides the quanser_runtime and hil libraries), not only its "
            "Python wheels. " + HIL_INSTALL.split(". ", 1)[1]
        ) from None
    return qh


def open_card(config: HardwareConfig) -> Any:
    """Open the real card named by ``config`` (``HIL(card, board)``)."""
    qh = _quanser()
    try:
        return qh.HIL(config.card, config.board)
    except qh.HILError as exc:
        hint = (
            "Is Quanser Interactive Labs running with the Aero 2 open, and is the port right?"
            if config.is_virtual
            else "Is the Aero connected and powered, and is the card type right (Aero 2: quanser_aero2_usb, "
            "Aero 1: quanser_aero_usb)?"
        )
        raise RuntimeError(
            f"cannot open the HIL card {config.card!r} board {config.board!r}: {card_error_text(exc)}. {hint}"
        ) from None


class _Constants:
    """The HIL enumerations a plant passes to its card: Quanser's own, or the simulated card's."""

    def __init__(self, card: Any) -> None:
        if isinstance(card, SimulatedHIL):
            src: Any = SimulatedHIL
            self.clock0, self.infinite = src.HARDWARE_CLOCK_0, src.INFINITE
            self.overflow = dict(src.OVERFLOW_MODES)
            self.digital_low, self.quadrature_4x = src.DIGITAL_STATE_LOW, src.ENCODER_QUADRATURE_4X
            return
        qh = _quanser()
        from quanser.hardware.enumerations import BufferOverflowMode as B

        self.clock0, self.infinite = qh.Clock.HARDWARE_CLOCK_0, type(card).INFINITE
        self.overflow = {"error": B.ERROR_ON_OVERFLOW, "wait": B.WAIT_ON_OVERFLOW, "overwrite": B.OVERWRITE_ON_OVERFLOW}
        self.digital_low, self.quadrature_4x = qh.DigitalState.LOW, qh.EncoderQuadratureMode.X4


# ---------------------------------------------------------------------------
# Homing
# ---------------------------------------------------------------------------


class HomingServo:
    """The built-in homing controller of a reset: PID by pole placement on the nominal model.

    With ``w' = -a w + b u`` (``a = Dy/Jy``, ``b = -2 Kyp/Jy``) and
    ``u = Kp e - Kd w + Ki int e``, the closed loop's characteristic polynomial is
    ``s^3 + (a + b Kd) s^2 + b Kp s + b Ki``; the gains put its three roots at ``-p``.
    The integral acts within ``band`` of the target only (it breaks the static friction
    near the end), and stops while the command saturates.  An SB3-style policy on the
    environment's observation; ``state`` is ``[integral]`` per row.
    Any other policy can home instead (``homing=``), e.g. the LQI baseline; but its
    integral acts only within 0.9 deg (tuned for the step specs), so on ``lab`` it stops
    about 1 deg short of a target 30 deg away, outside the default 0.5 deg
    ``homing_tolerance_deg``.
    """

    def __init__(self, params: AeroParams, dt: float, pole: float = 3.0, band: float = math.radians(5.0)) -> None:
        a = params.Dy / params.Jy
        b = -2.0 * params.Kyp / params.Jy
        self.kd = (3.0 * pole - a) / b
        self.kp = 3.0 * pole**2 / b
        self.ki = pole**3 / b
        self.dt = validate_dt(dt)
        self.band = band
        self.voltage_limit = params.voltage_limit

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3 predictor protocol."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        e, w = o[:, OBS["error"]], o[:, OBS["gyro_rate"]]
        st = np.zeros(o.shape[0]) if state is None else np.array(state, dtype=float).reshape(o.shape[0])
        z = np.where(setpoint_moved(o), 0.0, st)  # a new target restarts it
        z_try = np.where(np.abs(e) <= self.band, z + e * self.dt, z)
        u = self.kp * e - self.kd * w + self.ki * z_try
        z = np.where(np.abs(u) > self.voltage_limit, z, z_try)
        u = np.clip(self.kp * e - self.kd * w + self.ki * z, -self.voltage_limit, self.voltage_limit)
        return (u / self.voltage_limit).astype(np.float32).reshape(-1, 1), z[:, None]


# ---------------------------------------------------------------------------
# The plant
# ---------------------------------------------------------------------------

_DEG = math.pi / 180.0


class HardwarePlant:
    """A real Aero (or a :class:`SimulatedHIL`) as a :class:`~halfquad_gym.plant.Plant`.

    Parameters
    ----------
    dt : float
        Control period, s; a whole number of card samples (``dt * config.sample_rate``).
    config : HardwareConfig, optional
        Wiring, limits and timing (the Aero 2 defaults).
    card : object, optional
        An open card with the HIL API, e.g. :class:`SimulatedHIL`; by default the real
        card ``HIL(config.card, config.board)`` is opened (:class:`HardwareUnavailable`
        when Quanser's API is missing).
    params : AeroParams, str or Profile, optional
        The nominal model (``lab`` by default): the homing controller is designed on it,
        and :attr:`params` (observation bounds, voltage limit) derives from it.
    homing : policy, optional
        A policy with SB3's ``predict`` that brings the yaw to the initial yaw at reset;
        :class:`HomingServo` by default.
    clock : callable, optional
        Seconds, monotonic (``time.monotonic``): the lateness of each period is measured
        on it.  A :class:`SimulatedHIL` on its virtual clock brings its own.

    The card is opened and armed here; use the plant as a context manager, or call
    :meth:`close` (it is also called at interpreter exit).
    """

    def __init__(
        self,
        dt: float = 0.02,
        config: HardwareConfig | None = None,
        card: Any = None,
        params: AeroParams | str | Profile | None = None,
        homing: Any = None,
        clock: Callable[[], float] = time.monotonic,
        monitor: tuple[int, ...] = (),
    ) -> None:
        cfg = config if config is not None else HardwareConfig()
        if not isinstance(cfg, HardwareConfig):
            raise ValueError(f"config must be a HardwareConfig, got {type(cfg).__name__}")
        self.dt = validate_dt(dt)
        n = self.dt * cfg.sample_rate
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise ValueError(
                f"dt={dt!r} s is not a whole number of card samples at {cfg.sample_rate:g} Hz; allowed: "
                f"multiples of {1.0 / cfg.sample_rate:g} s (e.g. 0.002, 0.01, 0.02)"
            )
        self.config = cfg
        self._n_sub = int(round(n))
        self._T = 1.0 / cfg.sample_rate
        nominal = params if isinstance(params, AeroParams) else get_profile(params or "lab").nominal
        self._params = replace(nominal, voltage_limit=cfg.voltage_limit, encoder_counts=cfg.counts_per_rev)
        self.homing = homing
        self._clock = clock
        self._q = 2.0 * math.pi / cfg.counts_per_rev
        self._ao, self._do = _channels(*cfg.motor_channels), _channels(*cfg.enable_channels)
        self._led = None if cfg.led_channels is None else _channels(*cfg.led_channels)
        self._enc = _channels(cfg.encoder_channel)
        # the rate channel first, then any channels a caller monitors (the wiring check reads them all)
        if cfg.rate_source == "gyro":
            rate_ch, self._rate_scale = cfg.gyro_channel, cfg.gyro_sign
        else:  # counts/s -> rad/s; the velocity counts the way the encoder does
            rate_ch, self._rate_scale = cfg.velocity_channel, cfg.encoder_sign * self._q
        self.monitor_channels = tuple(int(c) for c in monitor if int(c) != rate_ch)
        self._oth = _channels(rate_ch, *self.monitor_channels)
        self._enc_buf = np.zeros(1, dtype=np.int32)
        self._oth_buf = np.zeros(self._oth.size, dtype=np.float64)
        #: per sample while ``monitor`` is given: (card time, voltage, yaw, rate, *monitored values)
        self.monitored: list[tuple[float, ...]] = []
        self._signs = np.array(cfg.motor_signs, dtype=np.float64)
        w = max(2, int(round(0.1 * cfg.sample_rate)))  # 0.1 s window for the encoder/gyro check
        self._win_yaw: collections.deque[float] = collections.deque(maxlen=w + 1)
        self._win_gyro: collections.deque[float] = collections.deque(maxlen=w)
        self._recent: collections.deque[tuple[float, float, float, float]] = collections.deque(
            maxlen=int(60 * cfg.sample_rate)
        )
        self._task: Any = None
        self._card: Any = None
        self._closed = False
        self._armed = False
        self._tripped: str | None = None
        self._u = 0.0
        self._yaw = self._rate = 0.0
        self._t = 0.0  # card time of the last sample, s
        self.periods = self.missed_deadlines = 0
        self.lateness = self.max_lateness = self._late_sum = 0.0
        self._reset_counters()
        self._prev_sigterm: Any = None
        self._card = card if card is not None else open_card(cfg)
        if isinstance(card, SimulatedHIL) and not card.realtime:
            self._clock = card.now  # a virtual clock: the host is never late on it
        atexit.register(self.close)
        self._install_sigterm()
        try:
            self._k = _Constants(self._card)
            self._configure()
            self._arm()
        except BaseException:
            self.close()
            raise

    # -- the Plant protocol -------------------------------------------------
    @property
    def params(self) -> AeroParams:
        """The nominal model with the configured voltage limit and encoder."""
        return self._params

    @property
    def card(self) -> Any:
        """The open card (Quanser's ``HIL`` or a :class:`SimulatedHIL`), for immediate reads."""
        return self._card

    @property
    def armed(self) -> bool:
        """True while the watchdog runs and the amplifiers may be on; False once parked."""
        return self._armed

    def reset(self, yaw0: float, rng: np.random.Generator | None = None) -> None:
        """Re-arm, wait until the yaw is still, home it to ``yaw0`` (rad) and wait again.

        Re-arming clears any watchdog expiry first, so a reset after a host stall, a
        trip or a park always starts cleanly.  Raises :class:`HomingError` (outputs at
        0 V) when the yaw does not come to rest within ``settle_timeout`` or does not
        reach ``yaw0`` within ``homing_timeout``.
        """
        self._require_open()
        self._arm()
        self._wait_still()
        if abs(self._yaw - yaw0) > self.config.homing_tolerance_deg * _DEG:
            self._home(float(yaw0))
            self._wait_still()
        self._reset_counters()

    def apply(self, voltage: float) -> float:
        """Write ``voltage`` (saturated), then read this period's samples; returns the voltage written."""
        self._require_open()
        if self._tripped is not None:
            raise SafetyTrip(f"the plant tripped ({self._tripped}); call reset() to re-arm it")
        if not self._armed:
            raise RuntimeError("the plant is parked (0 V, amplifiers off, watchdog stopped); call reset() to re-arm it")
        v = float(voltage)
        if not math.isfinite(v):
            raise ValueError(f"voltage must be finite, got {voltage!r}")
        lim = self.config.voltage_limit
        u = lim if v > lim else (-lim if v < -lim else v)
        try:
            late = self._clock() - (self._t0 + self._m * self._T)
            self.lateness = late
            self.max_lateness = max(self.max_lateness, late)
            self._late_sum += late
            if late > self.config.deadline_fraction * self.dt:
                self.missed_deadlines += 1
            self._write(u)
            for _ in range(self._n_sub):
                self._sample()
            self.periods += 1
            c = self.config
            if self.periods >= c.min_periods and self.missed_deadlines > c.max_missed_fraction * self.periods:
                self._trip(
                    f"{self.missed_deadlines} of {self.periods} periods were late (their voltage came more than "
                    f"{c.deadline_fraction:g} dt after the sample; allowed {c.max_missed_fraction:.0%}): the loop "
                    "cannot keep up with dt"
                )
        except SafetyTrip:
            raise
        except BaseException:
            self._quiet_zero()
            raise
        return u

    def measure(self) -> tuple[float, float]:
        """Encoder yaw (rad, 0 where opened) and yaw rate (rad/s, from ``rate_source``) of the last sample."""
        return self._yaw, self._rate

    def truth(self) -> None:
        """Unknown on hardware."""
        return None

    def park(self) -> None:
        """The safe state between episodes: 0 V, amplifiers off, LED red, task deleted, watchdog stopped.

        Nothing reloads the watchdog between episodes (the host may write a CSV,
        train, or wait for the user), so it is stopped rather than left to expire;
        :meth:`reset` re-arms the card cleanly.  Idempotent; a no-op once closed.
        """
        if self._card is None or self._closed or not self._armed:
            return
        card = self._card
        self._armed = False
        errors: list[str] = []
        for what, fn in self._stop_steps(card):
            try:
                fn()
            except Exception as exc:
                errors.append(f"{what}: {card_error_text(exc)}")
        self._u = 0.0
        if errors:
            warnings.warn("parking the Aero: " + "; ".join(errors), RuntimeWarning, stacklevel=2)

    def summary(self) -> dict[str, Any]:
        """Timing of the episode so far: periods, late periods, mean and largest lateness (s)."""
        return {
            "periods": self.periods,
            "missed_deadlines": self.missed_deadlines,
            "max_lateness_s": self.max_lateness,
            "mean_lateness_s": self._late_sum / max(self.periods, 1),
            "deadline_s": self.config.deadline_fraction * self.dt,
            "tripped": self._tripped,
        }

    def close(self) -> None:
        """Quanser's stop sequence, then close the card (idempotent).

        Stop the task; 0 V, amplifiers off, LED red; delete the task; stop the watchdog;
        close.  Every step runs whatever the one before did; failures are reported in
        one warning, each with the card's own message.
        """
        if self._closed:
            return
        self._closed = True
        self._armed = False
        card = self._card
        errors: list[str] = []
        interrupted: list[BaseException] = []

        def attempt(what: str, fn: Callable[[], Any]) -> None:
            try:
                fn()
            except Exception as exc:  # every step runs, whatever the one before did
                errors.append(f"{what}: {card_error_text(exc)}")
            except BaseException as exc:  # a second Ctrl-C: finish closing first, then raise it
                interrupted.append(exc)
                errors.append(f"{what}: interrupted")

        if card is not None:
            for what, fn in self._stop_steps(card):
                attempt(what, fn)
            attempt("close card", card.close)
        self._restore_sigterm()
        atexit.unregister(self.close)
        if errors:
            warnings.warn("closing the Aero: " + "; ".join(errors), RuntimeWarning, stacklevel=2)
        if interrupted:
            raise interrupted[0]

    def __enter__(self) -> HardwarePlant:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- internals ------------------------------------------------------------
    def _reset_counters(self) -> None:
        self.periods = 0
        self.missed_deadlines = 0
        self.lateness = 0.0
        self.max_lateness = 0.0
        self._late_sum = 0.0

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("the hardware plant is closed; make a new one")

    def _led_write(self, rgb: tuple[float, float, float]) -> None:
        if self._led is not None:
            self._card.write_other(self._led, 3, np.array(rgb, dtype=np.float64))

    def _configure(self) -> None:
        """Quanser's start sequence, once at open (QUARC's Aero models; PAL's Aero 2 driver).

        Clear any watchdog expiry left from an earlier program; set the analog output
        range to +/-24 V and write 0 V, with 0 V as their expiration state; set the
        digital directions (enables 0 and 1 are outputs) before anything enables the
        amplifiers, keep them low, low on expiry; the yaw encoder in 4x quadrature,
        counting from 0; the LED red (stopped), blue on expiry.
        """
        card, k = self._card, self._k
        card.watchdog_clear()
        lim = np.full(2, AMPLIFIER_LIMIT, dtype=np.float64)
        card.set_analog_output_ranges(self._ao, 2, -lim, lim)
        card.write_analog(self._ao, 2, np.zeros(2, dtype=np.float64))
        card.set_digital_directions(None, 0, self._do, 2)
        card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
        card.set_encoder_quadrature_mode(self._enc, 1, np.full(1, k.quadrature_4x, dtype=np.int32))
        card.set_encoder_counts(self._enc, 1, np.zeros(1, dtype=np.int32))
        self._led_write(LED_STOPPED)

    def _stop_steps(self, card: Any) -> list[tuple[str, Callable[[], Any]]]:
        """Quanser's stop sequence as named steps: stop the task; 0 V, enables low, LED red; delete; stop watchdog.

        After an expiry the card refuses writes until the watchdog is cleared (it has
        already set the expiration states), so it is stopped and cleared first.
        """
        steps: list[tuple[str, Callable[[], Any]]] = []
        task = self._task
        if task is not None:
            steps.append(("stop task", lambda: card.task_stop(task)))
        if _expired(card):
            steps += [("stop watchdog", card.watchdog_stop), ("clear watchdog", card.watchdog_clear)]
        steps += [
            ("write 0 V", lambda: card.write_analog(self._ao, 2, np.zeros(2, dtype=np.float64))),
            ("disable amplifiers", lambda: card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))),
        ]
        if self._led is not None:
            steps.append(("LED red", lambda: self._led_write(LED_STOPPED)))
        if task is not None:

            def delete() -> None:
                card.task_delete(task)
                self._task = None

            steps.append(("delete task", delete))
        steps.append(("stop watchdog", card.watchdog_stop))
        return steps

    def _arm(self) -> None:
        """Re-arm from any state: clear an expiry first, known outputs, a fresh watchdog and reader task.

        The order matters after an expiry: the card refuses every write until
        ``watchdog_clear``, so the watchdog is stopped and cleared before the first
        write.  Then 0 V and amplifiers off; the old task gone; the expiration states
        (0 V, enables low, LED blue); the watchdog started; the reader task with its
        overflow mode set explicitly; one sample read; the amplifiers on, the LED green.
        """
        card, c, k = self._card, self.config, self._k
        card.watchdog_stop()
        if _expired(card):
            card.watchdog_clear()
        card.write_analog(self._ao, 2, np.zeros(2, dtype=np.float64))
        card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
        if self._task is not None:
            card.task_stop(self._task)
            card.task_delete(self._task)
            self._task = None
        card.watchdog_set_analog_expiration_state(self._ao, 2, np.zeros(2, dtype=np.float64))
        # expiration states are DigitalState values (a C enum, int32): LOW = amplifiers off
        card.watchdog_set_digital_expiration_state(self._do, 2, np.full(2, k.digital_low, dtype=np.int32))
        if self._led is not None:
            card.watchdog_set_other_expiration_state(self._led, 3, np.array(LED_EXPIRED, dtype=np.float64))
        card.watchdog_start(c.watchdog_timeout)
        self._task = card.task_create_reader(int(c.sample_rate), None, 0, self._enc, 1, None, 0,
                                             self._oth, int(self._oth.size))  # fmt: skip
        card.task_set_buffer_overflow_mode(self._task, k.overflow[c.overflow_mode])
        card.task_start(self._task, k.clock0, c.sample_rate, k.infinite)
        self._tripped = None
        self._armed = True
        self._m = -1
        self._t0 = math.inf
        self._win_yaw.clear()
        self._win_gyro.clear()
        self._disagree = 0.0
        self._sample()
        card.write_digital(self._do, 2, np.ones(2, dtype=np.int8))
        self._led_write(LED_RUNNING)
        self._u = 0.0

    def _write(self, u: float) -> None:
        try:
            self._card.write_analog(self._ao, 2, self._signs * u)
        except Exception as exc:
            if _expired(self._card):
                self._expired_trip(exc)
            raise
        self._u = u

    def _expired_trip(self, exc: BaseException | None = None) -> None:
        seen = f" ({card_error_text(exc)})" if exc is not None else ""
        self._trip(
            f"the watchdog expired{seen}: the host did not read the card for more than watchdog_timeout="
            f"{self.config.watchdog_timeout:g} s, so the card set 0 V and the amplifiers off itself. Call reset() "
            "to re-arm; avoid blocking work (file I/O, training, prints to a slow terminal) inside an episode",
            kind=WatchdogExpired,
        )

    def _sample(self) -> None:
        """Read one sample (blocking until it is due), reload the watchdog, check the limits."""
        card, c = self._card, self.config
        card.task_read(self._task, 1, None, self._enc_buf, None, self._oth_buf)
        now = self._clock()
        self._m += 1
        self._t0 = min(self._t0, now - self._m * self._T)
        if not card.watchdog_reload():
            self._expired_trip()
        yaw = c.encoder_sign * float(self._enc_buf[0]) * self._q
        rate = self._rate_scale * float(self._oth_buf[0])
        self._t = self._m * self._T
        self._yaw, self._rate = yaw, rate
        self._recent.append((self._t, self._u, yaw, rate))
        if self.monitor_channels:
            self.monitored.append((self._t, self._u, yaw, rate, *(float(x) for x in self._oth_buf[1:])))
        wy, wg = self._win_yaw, self._win_gyro
        wy.append(yaw)
        wg.append(rate)
        enc_rate = None
        if len(wy) == wy.maxlen:
            enc_rate = (wy[-1] - wy[0]) / ((len(wy) - 1) * self._T)
            gyr = sum(wg) / len(wg)
            if abs(enc_rate - gyr) > c.disagreement_deg * _DEG:
                self._disagree += self._T
                if self._disagree > c.disagreement_time:
                    self._trip(
                        f"the encoder ({enc_rate / _DEG:.1f} deg/s) and the {c.rate_source} rate "
                        f"({gyr / _DEG:.1f} deg/s) disagreed by more than {c.disagreement_deg:g} deg/s for "
                        f"{c.disagreement_time:g} s: check the wiring, encoder_sign and gyro_sign "
                        "(halfquad check --hardware finds them)"
                    )
            else:
                self._disagree = 0.0
        fastest = max(abs(rate), abs(enc_rate) if enc_rate is not None else 0.0)
        if fastest > c.max_rate_deg * _DEG:
            self._trip(f"the yaw rate reached {fastest / _DEG:.0f} deg/s (limit max_rate_deg={c.max_rate_deg:g})")

    def _trip(self, reason: str, kind: type[SafetyTrip] = SafetyTrip) -> None:
        failed = self._quiet_zero()
        self._tripped = reason
        where = ""
        if self.config.trip_log:
            try:
                buf = io.StringIO()
                w = csv.writer(buf)
                w.writerow(["t", "voltage", "yaw", "gyro"])
                w.writerows([f"{t:.6f}", f"{u:.6g}", f"{y:.10g}", f"{g:.10g}"] for t, u, y, g in self._recent)
                atomic_write_text(self.config.trip_log, buf.getvalue())
                where = f"; the last {len(self._recent)} samples are in {self.config.trip_log}"
            except OSError as exc:
                where = f"; the trip log could not be written ({exc})"
        outputs = "Outputs set to 0 V and amplifiers off"
        if failed:
            outputs = f"The card refused the safe writes ({failed}); it holds its watchdog expiration states"
        raise kind(f"safety trip: {reason}. {outputs}{where}")

    def _quiet_zero(self, disable: bool = True) -> str:
        """0 V (and amplifiers off), whatever state the card is in; the card's errors, if any, as text."""
        failed: list[str] = []
        try:
            self._card.write_analog(self._ao, 2, np.zeros(2, dtype=np.float64))
        except Exception as exc:
            failed.append(card_error_text(exc))
        if disable:
            try:
                self._card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
            except Exception as exc:
                failed.append(card_error_text(exc))
        self._u = 0.0
        return "; ".join(failed)

    def _observation(self, r: float, prev: float, integral: float) -> np.ndarray:
        """The environment's observation while homing to the fixed target ``r`` (no reference steps)."""
        o = np.zeros(len(OBS_NAMES))
        o[OBS["error"]], o[OBS["gyro_rate"]] = r - self._yaw, self._rate
        o[OBS["prev_action"]], o[OBS["error_integral"]] = prev, integral
        return o

    def _wait_still(self) -> None:
        """0 V until the yaw rate stays below ``still_rate_deg`` and the yaw within 3 counts for ``still_time``."""
        c = self.config
        t, held, anchor = 0.0, 0.0, self._yaw
        while held < c.still_time:
            self.apply(0.0)
            t += self.dt
            if abs(self._rate) < c.still_rate_deg * _DEG and abs(self._yaw - anchor) <= 3 * self._q:
                held += self.dt
            else:
                held, anchor = 0.0, self._yaw
            if t > c.settle_timeout:
                self._quiet_zero()
                raise HomingError(
                    f"the yaw did not come to rest within settle_timeout={c.settle_timeout:g} s "
                    f"(rate {self._rate / _DEG:.1f} deg/s); outputs set to 0 V"
                )

    def _home(self, target: float) -> None:
        """Bring the yaw to ``target`` with the homing policy, bounded in time and voltage."""
        c = self.config
        policy = self.homing if self.homing is not None else HomingServo(self._params, self.dt)
        vh = min(c.homing_voltage, c.voltage_limit)
        state, prev, integral, t, held = None, 0.0, 0.0, 0.0, 0.0
        start = np.ones(1, dtype=bool)
        while held < c.still_time:
            obs = self._observation(target, prev, integral)
            action, state = policy.predict(obs[None, :], state=state, episode_start=start, deterministic=True)
            start = np.zeros(1, dtype=bool)
            a = float(np.asarray(action, dtype=float).reshape(-1)[0])
            a = max(-1.0, min(1.0, a)) if math.isfinite(a) else 0.0
            self.apply(max(-vh, min(vh, a * self._params.voltage_limit)))
            prev = a
            e = target - self._yaw
            integral = max(-INTEGRAL_BOUND, min(INTEGRAL_BOUND, integral + e * self.dt))
            t += self.dt
            near = abs(e) <= c.homing_tolerance_deg * _DEG and abs(self._rate) < c.still_rate_deg * _DEG
            held = held + self.dt if near else 0.0
            if t > c.homing_timeout:
                self._quiet_zero()
                raise HomingError(
                    f"homing to {math.degrees(target):.1f} deg did not settle within homing_timeout="
                    f"{c.homing_timeout:g} s (yaw {math.degrees(self._yaw):.1f} deg); outputs set to 0 V"
                )
        self.apply(0.0)

    def _install_sigterm(self) -> None:
        """SIGTERM -> SystemExit(143), so every ``finally`` and :meth:`close` run (main thread only)."""
        if threading.current_thread() is not threading.main_thread():
            return
        current = signal.getsignal(signal.SIGTERM)
        if current in (signal.SIG_DFL, None):
            self._prev_sigterm = current
            signal.signal(signal.SIGTERM, _terminate)

    def _restore_sigterm(self) -> None:
        if self._prev_sigterm is None or threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is _terminate:
            signal.signal(signal.SIGTERM, self._prev_sigterm)
        self._prev_sigterm = None


def _terminate(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


def _expired(card: Any) -> bool:
    try:
        return bool(card.watchdog_is_expired())
    except Exception:
        return False


# ---------------------------------------------------------------------------
# The simulated card
# ---------------------------------------------------------------------------


class SimulatedHILError(Exception):
    """What the simulated card raises where Quanser's wrapper raises ``HILError``.

    As the real one: a negative ``error_code``, the message from
    :meth:`get_error_message`, and ``str()`` is only the code.  -431 (a write after a
    watchdog expiry) and -111 (a reader buffer overflow after a host stall) are the
    codes that Quanser's wrapper gave over a stand-in of its C library; the others are
    this card's own.
    """

    def __init__(self, error_code: int, message: str) -> None:
        super().__init__(error_code)
        self.error_code = int(error_code)
        self._message = message

    def get_error_message(self) -> str:
        """The error's message (Quanser: the C library's text for the code)."""
        return self._message

    def __str__(self) -> str:
        return str(self.error_code)


#: the simulated card's error codes
ERR_INVALID, ERR_CLOSED, ERR_OVERFLOW, ERR_EXPIRED, ERR_NOT_OUTPUT, ERR_UNSUPPORTED, ERR_CARD = (
    -7,
    -13,
    -111,
    -431,
    -1055,
    -1056,
    -1057,
)

#: buffer element types of Quanser's wrapper (``ffi.from_buffer``): memoryview format and numpy dtype
_FORMATS = {"uint32": ("I", np.uint32), "float64": ("d", np.float64), "int32": ("i", np.int32), "int8": ("b", np.int8)}


class SimulatedHIL:
    """A Quanser HIL card with a simulated Aero 2 behind it, as strict as Quanser's wrapper.

    Parameters
    ----------
    card_type, card_identifier : str
        As for ``HIL(card_type, card_identifier)``: ``quanser_aero2_usb`` (or the Aero 1's
        ``quanser_aero_usb``); an identifier with ``@tcpip://`` is the QLabs virtual
        Aero 2, which alone accepts the waiting overflow mode.
    profile : str, Profile or AeroParams
        The simulated Aero (``lab`` by default; a randomised profile draws one plant).
    seed : int
        Seed of that draw and of the gyro's bias and noise.
    realtime : bool
        ``True`` (default): ``task_read`` waits for the wall clock.  ``False``: a virtual
        clock; ``task_read`` returns at once and time advances one sample per read.
    wiring : HardwareConfig
        How the Aero is really wired (the Aero 2 defaults): which motor sign turns the
        yaw which way, which gyro axis is yaw and its sign, the encoder's direction.  A
        plant opened with another configuration sees the consequences.
    record_path : str, optional
        Where :meth:`close` writes the card's record as JSON (atomically).
    faults : collection of str, optional
        ``"dead_encoder"``: the yaw encoder never counts (nor does its velocity).
    read_latency : float, optional
        Host seconds each sample's read costs beyond waiting for it (a slow link).  Above
        the sample period the host falls further behind at every sample: a card that
        stays late.

    Every call checks what Quanser's wrapper passes to ``ffi.from_buffer``: channel
    arrays ``uint32``, analog and other buffers ``float64``, encoder buffers ``int32``,
    digital buffers ``int8``, ``DigitalState`` and mode arrays ``int32``; a list raises
    ``TypeError`` as the wrapper does, and so does a wrong dtype, which the wrapper
    would silently reinterpret.  Channels outside the Aero 2's map, a digital write
    before ``set_digital_directions``, a write after a watchdog expiry (until
    ``watchdog_clear``) and a reader buffer overflow in the error mode raise
    :class:`SimulatedHILError`, which behaves like ``HILError``.

    The record (:meth:`record`) holds every write with its card time, the calls'
    events (configuration, digital and LED writes, watchdog, task) in order and, per
    sample, the voltage the motors saw and the true yaw.
    """

    INFINITE = -1
    HARDWARE_CLOCK_0 = 0
    DIGITAL_STATE_LOW = 0
    ENCODER_QUADRATURE_4X = 4
    #: Quanser's BufferOverflowMode values
    OVERFLOW_MODES = {"error": 0, "overwrite": 1, "discard": 2, "wait": 3}
    CARD_TYPES = ("quanser_aero2_usb", "quanser_aero_usb")
    ANALOG_OUTPUTS = ANALOG_INPUTS = DIGITAL_OUTPUTS = (0, 1)
    ENCODERS = (0, 1, 2, 3)
    OTHER_INPUTS = (*GYRO_CHANNELS, *ACCEL_CHANNELS, *VELOCITY_CHANNELS)
    OTHER_OUTPUTS = LED_CHANNELS

    def __init__(
        self,
        card_type: str = "quanser_aero2_usb",
        card_identifier: str = "0",
        *,
        profile: str | Profile | AeroParams = "lab",
        seed: int = 0,
        realtime: bool = True,
        wiring: HardwareConfig | None = None,
        record_path: str | None = None,
        faults: Collection[str] = (),
        read_latency: float = 0.0,
    ) -> None:
        self.card_type, self.card_identifier = str(card_type), str(card_identifier)
        if self.card_type not in self.CARD_TYPES:
            raise SimulatedHILError(ERR_CARD, f"unknown card type {card_type!r}; this card is {self.CARD_TYPES}")
        self.virtual_twin = "@tcpip://" in self.card_identifier
        if self.virtual_twin and self.card_type != "quanser_aero2_usb":
            raise SimulatedHILError(ERR_CARD, "QLabs has a virtual Aero 2 only: card type quanser_aero2_usb")
        unknown = sorted(set(faults) - {"dead_encoder"})
        if unknown:
            raise ValueError(f"unknown faults {unknown}; allowed: ['dead_encoder']")
        if not (0.0 <= float(read_latency) < 1.0):
            raise ValueError(f"read_latency={read_latency!r} s; allowed [0, 1) s")
        self.faults = frozenset(faults)
        self.read_latency = float(read_latency)
        self.wiring = wiring if wiring is not None else HardwareConfig()
        prof = Profile("card", profile) if isinstance(profile, AeroParams) else get_profile(profile)
        self._rng = np.random.default_rng(seed)
        self._axes_rng = np.random.default_rng([seed, 1])  # the gyro's other axes, apart from the plant's draws
        self.params = prof.sample(self._rng)
        self.realtime = bool(realtime)
        self.record_path = record_path
        self._q = 2.0 * math.pi / self.wiring.counts_per_rev
        self._plant = self._new_plant(1.0 / self.wiring.sample_rate)
        self._plant.reset(0.0, self._rng)
        self._t = 0.0  # simulated time, s
        self._lag = 0.0  # host time minus simulated time: grows while the twin waits for the host
        self._wall0 = time.monotonic()
        self._vnow = 0.0
        self.analog: dict[int, float] = {}
        self.digital: dict[int, int] = {}
        self.other: dict[int, float] = {}
        self._ranges: dict[int, tuple[float, float]] = {}
        self._outputs: set[int] = set()
        self._enc_offset: dict[int, int] = {}
        self.watchdog: dict[str, Any] = dict(
            armed=False, timeout=None, last_reload=0.0, expired=False, expired_at=None, reloads=0, max_reload_gap=0.0
        )
        self._wd_analog: dict[int, float] = {}
        self._wd_digital: dict[int, int] = {}
        self._wd_other: dict[int, float] = {}
        self._task: dict[str, Any] | None = None
        self._queue: collections.deque[tuple[float, int, float, float]] = collections.deque()
        # compact (array) records: a long run holds no per-write Python objects for the GC to scan
        kinds = ("analog", "digital", "other")
        self.writes: dict[str, array.array] = {k: array.array("d") for k in kinds}
        self.events: list[dict[str, Any]] = []
        self.samples: dict[str, array.array] = {k: array.array("d") for k in ("t", "voltage", "yaw")}
        self.closed = False
        self._event("open", card=self.card_type, board=self.card_identifier)

    # -- clock and physics ------------------------------------------------------
    def _new_plant(self, period: float) -> SimulatedPlant:
        return SimulatedPlant(replace(self.params, encoder_counts=self.wiring.counts_per_rev), period)

    def now(self) -> float:
        """Card time, s since the card was opened (virtual or wall clock)."""
        return time.monotonic() - self._wall0 if self.realtime else self._vnow

    def advance(self, seconds: float) -> None:
        """Virtual clock only: let ``seconds`` pass with no call from the host (a hung process)."""
        if self.realtime:
            raise RuntimeError("advance() is for the virtual clock (realtime=False)")
        self._vnow += float(seconds)
        self._catch_up()

    def _motor_voltage(self) -> float:
        """The yaw's voltage u from the two motors' outputs and amplifier enables."""
        w = self.wiring
        return 0.5 * sum(s * v for s, v in zip(w.motor_signs, self._motor_outputs(), strict=True))

    def _motor_outputs(self) -> list[float]:
        w = self.wiring
        return [
            self.analog.get(ch, 0.0) if self.digital.get(en, 0) else 0.0
            for ch, en in zip(w.motor_channels, w.enable_channels, strict=True)
        ]

    def _catch_up(self) -> None:
        """Advance the physics to now, sample by sample, with the outputs held (and the watchdog on guard).

        In the waiting overflow mode (the QLabs twin) the simulation stands still while
        the reader's buffer is full, until the host reads again.
        """
        now = self.now()
        period = self._plant.dt
        task = self._task
        while self._t + period <= now - self._lag + 1e-12:
            if task is not None and task["running"] and task["mode"] == "wait" and len(self._queue) >= task["buffer"]:
                self._lag = now - self._t  # the twin waits for the host
                break
            self._check_watchdog(self._t + self._lag)
            u = self._motor_voltage()
            self._plant.apply(u)
            self._t += period
            self._check_watchdog(self._t + self._lag)
            if task is not None and task["running"]:
                self._queue.append(self._read_sensors())
                if len(self._queue) > task["buffer"]:
                    if task["mode"] == "error":
                        task["overflow"] = True
                    elif task["mode"] == "overwrite":
                        self._queue.popleft()
                    elif task["mode"] == "discard":
                        self._queue.pop()
            s = self.samples
            s["t"].append(self._t)
            s["voltage"].append(u)
            s["yaw"].append(float(self._plant.state.psi))
        self._check_watchdog(now)

    def _check_watchdog(self, t: float) -> None:
        wd = self.watchdog
        if wd["armed"] and not wd["expired"] and t >= wd["last_reload"] + wd["timeout"] - 1e-12:
            wd["expired"], wd["expired_at"] = True, wd["last_reload"] + wd["timeout"]
            self.analog.update(self._wd_analog)
            self.digital.update(self._wd_digital)
            self.other.update(self._wd_other)
            self._event("watchdog_expired", t=wd["expired_at"], analog=dict(self.analog), digital=dict(self.digital),
                        other=dict(self.other))  # fmt: skip

    def _read_sensors(self) -> tuple[float, int, float, float]:
        """(time, raw yaw counts, gyro yaw rate, true yaw rate) of a sample, as wired."""
        enc, gyro = self._plant.measure()
        w = self.wiring
        raw = 0 if "dead_encoder" in self.faults else int(round(w.encoder_sign * enc / self._q))
        return self._t, raw, float(gyro), float(self._plant.state.omega)

    def _encoder_counts(self, ch: int, raw: int) -> int:
        return (raw if ch == self.wiring.encoder_channel else 0) + self._enc_offset.get(ch, 0)

    def _other_value(self, ch: int, sample: tuple[float, int, float, float]) -> float:
        """An 'other' input: the gyro (yaw on the wiring's axis and sign), accelerometer, encoder velocities."""
        _, _, gyro, omega = sample
        w = self.wiring
        if ch in GYRO_CHANNELS:
            if ch == w.gyro_channel:
                return w.gyro_sign * gyro
            return float(self._axes_rng.normal(0.0, self.params.gyro_noise_std))  # pitch and roll: at rest
        if ch in ACCEL_CHANNELS:
            return -9.81 if ch == ACCEL_CHANNELS[2] else 0.0  # level: gravity on z only
        if ch == VELOCITY_CHANNELS[0] + w.encoder_channel:  # the yaw encoder's velocity, counts/s
            return 0.0 if "dead_encoder" in self.faults else w.encoder_sign * omega / self._q
        if ch in VELOCITY_CHANNELS[:2]:  # rotor speed, counts/s (2048 counts/rev): about 19 rad/s per V
            v = self._motor_outputs()[VELOCITY_CHANNELS.index(ch)]
            return 19.0 * v * 2048.0 / (2.0 * math.pi)
        return 0.0  # pitch velocity: the pitch is locked

    def _event(self, name: str, **detail: Any) -> None:
        self.events.append({"t": detail.pop("t", self.now()), "event": name, **detail})

    def _require_open(self) -> None:
        if self.closed:
            raise SimulatedHILError(ERR_CLOSED, "the card is closed")

    def _buffer(self, what: str, buf: Any, kind: str, n: int, *, writable: bool = False) -> np.ndarray:
        """``buf`` as the wrapper's ``ffi.from_buffer`` takes it, checked; a numpy view on it."""
        fmt, dtype = _FORMATS[kind]
        try:
            mv = memoryview(buf)
        except TypeError:
            raise TypeError(
                f"{what} must be a buffer of {kind} (numpy dtype {kind}; the wrapper passes it to ffi.from_buffer), "
                f"got {type(buf).__name__}"
            ) from None
        if mv.format != fmt or mv.ndim != 1:
            got = getattr(buf, "dtype", mv.format)
            raise TypeError(f"{what} must be a 1-D buffer of {kind} (numpy dtype {kind}), got {got}")
        if writable and mv.readonly:
            raise TypeError(f"{what} must be writable")
        size = len(mv)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (0 <= n <= size):
            raise SimulatedHILError(ERR_INVALID, f"{what}: {n!r} elements asked of a buffer of {size}")
        return np.frombuffer(mv, dtype=dtype)

    def _channel_list(self, what: str, channels: Any, n: int, valid: tuple[int, ...]) -> list[int]:
        if channels is None:
            if n:
                raise SimulatedHILError(ERR_INVALID, f"{what}: no channel array for {n} channels")
            return []
        chs = [int(c) for c in self._buffer(what, channels, "uint32", n)[:n]]
        bad = [c for c in chs if c not in valid]
        if bad:
            raise SimulatedHILError(ERR_INVALID, f"{what}: invalid channel(s) {bad}; the Aero 2 has {list(valid)}")
        return chs

    # -- configuration ------------------------------------------------------------
    def set_analog_output_ranges(self, channels: Any, num_channels: int, minimums: Any, maximums: Any) -> None:
        """Set the analog outputs' ranges, V."""
        self._require_open()
        chs = self._channel_list("analog output channels", channels, num_channels, self.ANALOG_OUTPUTS)
        lo = self._buffer("minimums", minimums, "float64", num_channels)
        hi = self._buffer("maximums", maximums, "float64", num_channels)
        for c, a, b in zip(chs, lo, hi, strict=False):
            if not (-AMPLIFIER_LIMIT <= a < b <= AMPLIFIER_LIMIT):
                raise SimulatedHILError(ERR_INVALID, f"analog output range [{a}, {b}] V; the Aero takes [-24, 24]")
            self._ranges[c] = (float(a), float(b))
        self._event("set_analog_output_ranges", channels=chs, ranges=[self._ranges[c] for c in chs])

    def set_digital_directions(self, input_channels: Any, num_input_channels: int, output_channels: Any,
                               num_output_channels: int) -> None:  # fmt: skip
        """Make digital lines inputs or outputs (the amplifier enables are outputs)."""
        self._require_open()
        ins = self._channel_list("digital inputs", input_channels, num_input_channels, self.DIGITAL_OUTPUTS)
        outs = self._channel_list("digital outputs", output_channels, num_output_channels, self.DIGITAL_OUTPUTS)
        self._outputs.difference_update(ins)
        self._outputs.update(outs)
        self._event("set_digital_directions", inputs=ins, outputs=outs)

    def set_encoder_quadrature_mode(self, channels: Any, num_channels: int, modes: Any) -> None:
        """Set the encoders' quadrature mode (the Aero's: 4x)."""
        self._require_open()
        chs = self._channel_list("encoder channels", channels, num_channels, self.ENCODERS)
        m = [int(v) for v in self._buffer("modes", modes, "int32", num_channels)[:num_channels]]
        if any(v not in (0, 1, 2, 4) for v in m):
            raise SimulatedHILError(ERR_INVALID, f"quadrature modes {m}; allowed 0, 1, 2, 4")
        self._event("set_encoder_quadrature_mode", channels=chs, modes=m)

    # -- immediate I/O ------------------------------------------------------------
    def _write(self, kind: str, channels: Any, n: int, buffer: Any) -> None:
        self._require_open()
        self._catch_up()
        valid = {"analog": self.ANALOG_OUTPUTS, "digital": self.DIGITAL_OUTPUTS, "other": self.OTHER_OUTPUTS}[kind]
        chs = self._channel_list(f"{kind} output channels", channels, n, valid)
        raw = self._buffer(f"{kind} buffer", buffer, "int8" if kind == "digital" else "float64", n)[:n]
        vals = [int(bool(v)) if kind == "digital" else float(v) for v in raw]
        if self.watchdog["expired"]:
            self._event("write_refused", kind=kind, channels=chs, values=vals)
            raise SimulatedHILError(ERR_EXPIRED, "the watchdog has expired: outputs are locked until watchdog_clear()")
        if kind == "digital":
            bad = [c for c in chs if c not in self._outputs]
            if bad:
                raise SimulatedHILError(
                    ERR_NOT_OUTPUT, f"digital channel(s) {bad} are not outputs: call set_digital_directions first"
                )
        if kind == "analog":
            for c, v in zip(chs, vals, strict=True):
                lo, hi = self._ranges.get(c, (-AMPLIFIER_LIMIT, AMPLIFIER_LIMIT))
                if not lo <= v <= hi:
                    raise SimulatedHILError(ERR_INVALID, f"analog output {c}: {v} V outside its range [{lo}, {hi}]")
        outputs: dict[str, dict[int, Any]] = {"analog": self.analog, "digital": self.digital, "other": self.other}
        target = outputs[kind]
        target.update(zip(chs, vals, strict=True))
        # one row per write: time, then (channel, value) per channel
        self.writes[kind].extend([self.now(), float(len(chs)), *(x for cv in zip(chs, vals, strict=True) for x in cv)])
        if kind != "analog":
            self._event(f"write_{kind}", channels=chs, values=vals)

    def write_analog(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Set analog outputs, V (float64)."""
        self._write("analog", channels, num_channels, buffer)

    def write_digital(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Set digital outputs (int8, 0 or 1)."""
        self._write("digital", channels, num_channels, buffer)

    def write_other(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Set 'other' outputs (the LED, 11000 to 11002, 0 to 1; float64)."""
        self._write("other", channels, num_channels, buffer)

    def _read_now(self, kind: str, channels: Any, n: int, buffer: Any, valid: tuple[int, ...], element: str,
                  value: Callable[[int, tuple[float, int, float, float]], float]) -> None:  # fmt: skip
        """Immediate I/O: ``value(channel, sample)`` of this instant into ``buffer``, checked as the wrapper would."""
        self._require_open()
        self._catch_up()
        chs = self._channel_list(f"{kind} channels", channels, n, valid)
        out = self._buffer(f"{kind} buffer", buffer, element, n, writable=True)
        sample = self._read_sensors()
        for i, ch in enumerate(chs):
            out[i] = value(ch, sample)

    def read_encoder(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read encoder counts now (int32)."""
        self._read_now("encoder", channels, num_channels, buffer, self.ENCODERS, "int32",
                       lambda ch, sample: self._encoder_counts(ch, sample[1]))  # fmt: skip

    def read_other(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read 'other' inputs now (float64): gyro, accelerometer, encoder velocities."""
        self._read_now("other", channels, num_channels, buffer, self.OTHER_INPUTS, "float64", self._other_value)

    def read_analog(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read the motor currents now, A (float64): the voltage over the 8.4 ohm armature, at most 2 A."""
        self._read_now("analog input", channels, num_channels, buffer, self.ANALOG_INPUTS, "float64",
                       lambda ch, sample: max(-2.0, min(2.0, self._motor_outputs()[ch] / 8.4)))  # fmt: skip

    def set_encoder_counts(self, channels: Any, num_channels: int, counts: Any) -> None:
        """Make the encoders read ``counts`` (int32) now."""
        self._require_open()
        self._catch_up()
        chs = self._channel_list("encoder channels", channels, num_channels, self.ENCODERS)
        vals = self._buffer("counts", counts, "int32", num_channels)
        raw = self._read_sensors()[1]
        for ch, c in zip(chs, vals, strict=False):
            self._enc_offset[ch] = int(c) - (raw if ch == self.wiring.encoder_channel else 0)
        self._event("set_encoder_counts", channels=chs)

    # -- tasks ------------------------------------------------------------------
    def task_create_reader(
        self,
        samples_in_buffer: int,
        analog_channels: Any,
        num_analog_channels: int,
        encoder_channels: Any,
        num_encoder_channels: int,
        digital_channels: Any,
        num_digital_channels: int,
        other_channels: Any,
        num_other_channels: int,
    ) -> dict[str, Any]:
        """A reader task over encoder and 'other' channels (this card's tasks read no analog or digital inputs)."""
        self._require_open()
        if num_analog_channels or num_digital_channels:
            raise SimulatedHILError(ERR_UNSUPPORTED, "the simulated card's reader reads encoder and other channels")
        if isinstance(samples_in_buffer, bool) or not isinstance(samples_in_buffer, int) or samples_in_buffer < 1:
            raise SimulatedHILError(ERR_INVALID, f"samples_in_buffer={samples_in_buffer!r}; a positive int")
        self._task = {
            "buffer": int(samples_in_buffer),
            "encoders": self._channel_list("encoder channels", encoder_channels, num_encoder_channels, self.ENCODERS),
            "others": self._channel_list("other channels", other_channels, num_other_channels, self.OTHER_INPUTS),
            "running": False,
            "overflow": False,
            "mode": "error",  # Quanser's default
        }
        self._event("task_create_reader", buffer=int(samples_in_buffer), encoders=self._task["encoders"],
                    others=self._task["others"])  # fmt: skip
        return self._task

    def task_set_buffer_overflow_mode(self, task: Any, mode: int) -> None:
        """Set what a full reader buffer does: error (default), overwrite, discard, or wait (simulated cards only)."""
        self._require_open()
        task = self._known(task)
        names = {v: k for k, v in self.OVERFLOW_MODES.items()}
        if mode not in names:
            raise SimulatedHILError(ERR_INVALID, f"overflow mode {mode!r}; allowed {sorted(names)}")
        if names[mode] == "wait" and not self.virtual_twin:
            raise SimulatedHILError(
                ERR_UNSUPPORTED, "WAIT_ON_OVERFLOW is not supported by hardware cards (only by the QLabs virtual twin)"
            )
        task["mode"] = names[mode]
        self._event("task_set_buffer_overflow_mode", mode=names[mode])

    def task_start(self, task: Any, clock: Any, frequency: float, num_samples: int) -> None:
        """Start sampling at ``frequency`` Hz; the first sample is taken now."""
        self._require_open()
        self._catch_up()
        task = self._known(task)
        period = 1.0 / float(frequency)
        if not math.isclose(period, self._plant.dt, rel_tol=1e-12):
            state, bias, rng = self._plant.state, self._plant.bias, self._rng
            self._plant = self._new_plant(period)
            self._plant.reset(0.0, rng)
            self._plant.state, self._plant.bias = state, bias
        task["running"] = True
        task["overflow"] = False
        self._queue.clear()
        self._queue.append(self._read_sensors())
        self._event("task_start", clock=int(clock), frequency=float(frequency), mode=task["mode"])

    def task_read(self, task: Any, num_samples: int, analog_buffer: Any, encoder_buffer: Any,
                  digital_buffer: Any, other_buffer: Any) -> int:  # fmt: skip
        """The next ``num_samples`` samples, waiting for them (the loop's pace); returns how many were read."""
        self._require_open()
        task = self._known(task)
        if not task["running"]:
            raise SimulatedHILError(ERR_INVALID, "task_read on a task that is not running")
        n = int(num_samples)
        ne, no = len(task["encoders"]), len(task["others"])
        enc = self._buffer("encoder buffer", encoder_buffer, "int32", n * ne, writable=True) if ne else None
        oth = self._buffer("other buffer", other_buffer, "float64", n * no, writable=True) if no else None
        for k in range(n):
            self._catch_up()
            while not self._queue:
                due = self._t + self._plant.dt + self._lag
                if self.realtime:
                    time.sleep(max(0.0, due - self.now()))
                else:
                    self._vnow = max(self._vnow, due)
                self._catch_up()
            if task["overflow"]:
                raise SimulatedHILError(
                    ERR_OVERFLOW,
                    f"the reader's buffer of {task['buffer']} samples overflowed: samples were not read "
                    "in time (the host stalled)",
                )
            sample = self._queue.popleft()
            if self.read_latency:  # the link's cost of this read, on top of waiting for the sample
                if self.realtime:
                    time.sleep(self.read_latency)
                else:
                    self._vnow += self.read_latency
            if enc is not None:
                for i, ch in enumerate(task["encoders"]):
                    enc[k * ne + i] = self._encoder_counts(ch, sample[1])
            if oth is not None:
                for i, ch in enumerate(task["others"]):
                    oth[k * no + i] = self._other_value(ch, sample)
        return n

    def _known(self, task: Any) -> dict[str, Any]:
        if self._task is None or task is not self._task:
            raise SimulatedHILError(ERR_INVALID, "unknown task (created by task_create_reader, not deleted)")
        return self._task

    def task_stop(self, task: Any) -> None:
        """Stop sampling."""
        self._require_open()
        self._catch_up()
        self._known(task)["running"] = False
        self._event("task_stop")

    def task_delete(self, task: Any) -> None:
        """Delete the task."""
        self._require_open()
        if task is self._task:
            self._task = None
            self._queue.clear()
        self._event("task_delete")

    # -- watchdog ---------------------------------------------------------------
    def watchdog_set_analog_expiration_state(self, channels: Any, num_channels: int, voltages: Any) -> None:
        """Analog outputs (float64, V) the card sets when the watchdog expires."""
        self._require_open()
        chs = self._channel_list("analog output channels", channels, num_channels, self.ANALOG_OUTPUTS)
        vals = self._buffer("voltages", voltages, "float64", num_channels)
        self._wd_analog = {c: float(v) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_analog_expiration_state", values=dict(self._wd_analog))

    def watchdog_set_digital_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """Digital outputs the card sets when the watchdog expires (``DigitalState`` values, int32)."""
        self._require_open()
        chs = self._channel_list("digital output channels", channels, num_channels, self.DIGITAL_OUTPUTS)
        vals = self._buffer("states", states, "int32", num_channels)
        if any(int(v) not in (0, 1, 2, 3) for v in vals[:num_channels]):
            raise SimulatedHILError(ERR_INVALID, "digital expiration states are DigitalState values 0 to 3")
        self._wd_digital = {c: int(v == 1) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_digital_expiration_state", values=dict(self._wd_digital))

    def watchdog_set_other_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """'Other' outputs (float64; the LED) the card sets when the watchdog expires."""
        self._require_open()
        chs = self._channel_list("other output channels", channels, num_channels, self.OTHER_OUTPUTS)
        vals = self._buffer("states", states, "float64", num_channels)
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
        self._event("watchdog_start", timeout=float(timeout), analog=dict(self._wd_analog),
                    digital=dict(self._wd_digital), other=dict(self._wd_other))  # fmt: skip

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
    def is_valid(self) -> bool:
        """True while open."""
        return not self.closed

    def close(self) -> None:
        """Close the card; writes the record to ``record_path`` if given."""
        if self.closed:
            return
        self._catch_up()
        self._event("close")
        self.closed = True
        if self.record_path:
            self.save_record(self.record_path)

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


# ---------------------------------------------------------------------------
# The environment
# ---------------------------------------------------------------------------


class HalfQuadYawHardwareEnv(HalfQuadYawEnv):
    r"""``HalfQuadYawHardware-v1``: ``HalfQuadYaw-v1`` on a real Aero.

    The observation, action, reward and ``info`` are those of ``HalfQuadYaw-v1``
    (:class:`~halfquad_gym.env.HalfQuadYawEnv`), with the measured yaw where the truth is
    unknown (``info["yaw"]`` is the encoder's, and the reward uses it).  It runs in real
    time: each ``step`` holds the voltage for ``dt`` on the device.  ``info`` also holds
    ``missed_deadlines`` (late periods this episode) and ``lateness_s`` (this period's).

    ``reset`` re-arms the card, waits until the yaw is still, brings it to the episode's
    initial yaw with the homing controller (bounded in time and voltage) and waits
    again; it raises :class:`HomingError` if the yaw cannot get there.  At truncation
    the motors are set to 0 V.

    ## Arguments

    ```python
    gym.make("HalfQuadYawHardware-v1", card="quanser_aero2_usb", board="0", dt=0.02,
             reference="random_steps", episode_seconds=20.0, voltage_limit=None, config=None)
    ```

    * ``card``: the HIL card type, or an open card object such as :class:`SimulatedHIL`.
    * ``board``: the card identifier.
    * ``voltage_limit``: a lower limit than ``config.voltage_limit`` (24 V), V; the
      action 1.0 then means this voltage.
    * ``config``: a :class:`HardwareConfig` (wiring, safety limits, timing).
    * ``profile``: the nominal model (``lab``; a ``*.json`` profile file of this Aero),
      for the homing controller and the observation bounds.
    * ``homing``: a policy with SB3's ``predict`` used by ``reset`` (:class:`HomingServo`
      by default).
    * ``dt``, ``reference``, ``episode_seconds``, ``render_mode``: as ``HalfQuadYaw-v1``.

    ## Version History

    * v1 (0.2.0): first release, with ``HalfQuadYaw-v1``'s observation and reward (the
      version numbers of the two stay paired); ``HalfQuadYawHardware-v0``, the name the
      design uses, makes the same environment.
    """

    def __init__(
        self,
        card: Any = "quanser_aero2_usb",
        board: str = "0",
        voltage_limit: float | None = None,
        config: HardwareConfig | None = None,
        homing: Any = None,
        **kwargs: Unpack[EnvKwargs],
    ) -> None:
        if kwargs.get("params") is not None:
            raise ValueError("params is for the simulator; on hardware pass profile (the nominal model) instead")
        cfg = config if config is not None else HardwareConfig()
        changes: dict[str, Any] = {}
        if isinstance(card, str):
            changes.update(card=card, board=str(board))
        if voltage_limit is not None:
            if not (0.0 < float(voltage_limit) <= cfg.voltage_limit):
                raise ValueError(f"voltage_limit={voltage_limit!r} V; allowed (0, {cfg.voltage_limit:g}] V")
            changes["voltage_limit"] = float(voltage_limit)
        cfg = replace(cfg, **changes)
        dt = kwargs.get("dt", 0.02)
        plant = HardwarePlant(dt, cfg, card=None if isinstance(card, str) else card,
                              params=kwargs.get("profile", "lab"), homing=homing)  # fmt: skip
        try:
            super().__init__(plant=plant, **kwargs)
        except BaseException:
            plant.close()
            raise
        self.hardware: HardwarePlant = plant

    @property
    def profile(self) -> str:
        """Where the episodes run: ``"hardware"``, or ``"simulated-card"`` on a :class:`SimulatedHIL`."""
        return "simulated-card" if isinstance(self.hardware._card, SimulatedHIL) else "hardware"

    def _info(self, clipped: bool = False) -> dict[str, Any]:
        info = super()._info(clipped)
        info["missed_deadlines"] = self.hardware.missed_deadlines
        info["lateness_s"] = self.hardware.lateness
        return info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        out = super().step(action)
        if out[3]:  # between episodes the card is parked: nothing reloads the watchdog there
            self.hardware.park()
        return out
