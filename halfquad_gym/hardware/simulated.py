""":class:`SimulatedHIL`: a Quanser HIL card with a simulated Aero 2 behind it, as strict as Quanser's wrapper.

Only the tests and the CLI's ``--simulated-card`` import it; the package sees a card through its HIL API alone."""

from __future__ import annotations

import array
import collections
import json
import math
import os
import time
from collections.abc import Callable, Collection
from dataclasses import replace
from typing import Any

import numpy as np

from .. import sensors
from ..fileio import atomic_write_text
from ..params import AeroParams, Profile, get_profile
from ..plant import SimulatedPlant
from .config import (
    ACCEL_CHANNELS,
    AMPLIFIER_LIMIT,
    ARMATURE_OHMS,
    GYRO_CHANNELS,
    LED_CHANNELS,
    VELOCITY_CHANNELS,
    HardwareConfig,
)
from .wrapper_rules import (
    ERR_CARD,
    ERR_CLOSED,
    ERR_EXPIRED,
    ERR_INVALID,
    ERR_NOT_OUTPUT,
    ERR_OVERFLOW,
    ERR_UNSUPPORTED,
    UNSUPPORTED_CODES,
    SimulatedHILError,
    check_buffer,
    check_channels,
    hold_board,
)

__all__ = ["SimulatedHIL", "SimulatedHILError", "UNSUPPORTED_CODES", "VELOCITY_WINDOW"]

#: a window for the simulated encoder velocity's count difference, s (``SimulatedHIL(velocity_window=...)``)
VELOCITY_WINDOW = 0.02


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
    unsupported : collection of str, optional
        Optional configuration calls this card refuses as "not supported by this
        particular card" (Quanser's codes, :data:`UNSUPPORTED_CODES`):
        ``set_analog_output_ranges``, ``set_encoder_quadrature_mode``.
    velocity_window : float, optional
        The window of the encoder velocity's count difference, s (e.g.
        :data:`VELOCITY_WINDOW`, 20 ms): the yaw encoder's velocity channel then reads the
        counts gained over that window, per second, so it is quantised to one count per
        window and lags by half of it.  Quanser does not publish its cards' velocity
        filter; this is the simplest one a card computes from its counts.  ``None`` (the
        default): the true rate, in counts/s.
    exclusive : bool
        Hold the board against other processes, as a real driver does: a second
        exclusive card on the same type and identifier raises Quanser's -109 ("the board
        is in use by another process") until this one closes.  The CLI's
        ``--simulated-card`` opens its card so.
    read_latency : float, optional
        Host seconds each sample's read costs beyond waiting for it (a slow link).  Above
        the sample period the host falls further behind at every sample: a card that
        stays late.

    Notes
    -----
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
    OVERFLOW_CODES = {"error": 0, "overwrite": 1, "discard": 2, "wait": 3}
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
        unsupported: Collection[str] = (),
        exclusive: bool = False,
        velocity_window: float | None = None,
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
        if velocity_window is not None and not (0.0 < float(velocity_window) <= 1.0):
            raise ValueError(f"velocity_window={velocity_window!r} s; allowed None (the true rate) or (0, 1] s")
        bad = sorted(set(unsupported) - set(UNSUPPORTED_CODES))
        if bad:
            raise ValueError(f"unsupported={bad}: the optional calls a card may refuse are {sorted(UNSUPPORTED_CODES)}")
        self.unsupported = frozenset(unsupported)
        self._lock: Any = hold_board(self.card_type, self.card_identifier) if exclusive else None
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
        self._counts: collections.deque[int] | None = None
        if velocity_window is not None:
            n_window = max(1, int(round(velocity_window * self.wiring.sample_rate)))
            self._counts = collections.deque(maxlen=n_window + 1)
            self._counts.append(self._raw_counts(float(sensors.encoder(self._plant.state.psi, self._q))))
        self._velocity = 0.0  # counts/s, from count differences (:meth:`_count_velocity`)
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

    #: a stand-in card (what ``HalfQuadYawHardwareEnv`` reports as the run's profile, "simulated-card")
    simulated = True

    @property
    def hil_enumerations(self) -> dict[str, Any]:
        """This card's HIL enumerations, which a plant passes back to it in place of Quanser's."""
        return {"clock0": self.HARDWARE_CLOCK_0, "infinite": self.INFINITE, "overflow": dict(self.OVERFLOW_CODES),
                "digital_low": self.DIGITAL_STATE_LOW, "quadrature_4x": self.ENCODER_QUADRATURE_4X}  # fmt: skip

    @property
    def virtual_clock(self) -> Callable[[], float] | None:
        """The card's own clock on a virtual clock (the host is never late on it); ``None`` in real time."""
        return None if self.realtime else self.now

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
            self._count_velocity(period)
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

    def _raw_counts(self, enc: float) -> int:
        """The yaw encoder's counts for an encoder angle, as wired (0 from a dead encoder)."""
        return 0 if "dead_encoder" in self.faults else int(round(self.wiring.encoder_sign * enc / self._q))

    def _count_velocity(self, period: float) -> None:
        """The yaw encoder's velocity as a card computes it: a count difference over ``velocity_window``, per second.

        Quantised to one count per window (20 ms by default: 50 counts/s, 0.077 rad/s) and
        as noisy as the counts are, half a window late; it reads nothing of the true rate.
        """
        if self._counts is None:  # the true rate, in counts/s
            self._velocity = 0.0 if "dead_encoder" in self.faults else (
                self.wiring.encoder_sign * float(self._plant.state.omega) / self._q)  # fmt: skip
            return
        counts = self._raw_counts(float(sensors.encoder(self._plant.state.psi, self._q)))
        self._counts.append(counts)
        self._velocity = (self._counts[-1] - self._counts[0]) / ((len(self._counts) - 1) * period)

    def _read_sensors(self) -> tuple[float, int, float, float]:
        """(time, raw yaw counts, gyro yaw rate, yaw encoder velocity in counts/s) of a sample, as wired."""
        enc, gyro = self._plant.measure()
        return self._t, self._raw_counts(float(enc)), float(gyro), self._velocity

    def _encoder_counts(self, ch: int, raw: int) -> int:
        return (raw if ch == self.wiring.encoder_channel else 0) + self._enc_offset.get(ch, 0)

    def _other_value(self, ch: int, sample: tuple[float, int, float, float]) -> float:
        """An 'other' input: the gyro (yaw on the wiring's axis and sign), accelerometer, encoder velocities."""
        _, _, gyro, velocity = sample
        w = self.wiring
        if ch in GYRO_CHANNELS:
            if ch == w.gyro_channel:
                return w.gyro_sign * gyro
            return float(self._axes_rng.normal(0.0, self.params.gyro_noise_std))  # pitch and roll: at rest
        if ch in ACCEL_CHANNELS:
            return -9.81 if ch == ACCEL_CHANNELS[2] else 0.0  # level: gravity on z only
        if ch == VELOCITY_CHANNELS[0] + w.encoder_channel:  # the yaw encoder's velocity, counts/s
            return velocity
        if ch in VELOCITY_CHANNELS[:2]:  # rotor speed, counts/s (2048 counts/rev): about 19 rad/s per V
            v = self._motor_outputs()[VELOCITY_CHANNELS.index(ch)]
            return 19.0 * v * 2048.0 / (2.0 * math.pi)
        return 0.0  # pitch velocity: the pitch is locked

    def _event(self, name: str, **detail: Any) -> None:
        self.events.append({"t": detail.pop("t", self.now()), "event": name, **detail})

    def _require_open(self) -> None:
        if self.closed:
            raise SimulatedHILError(ERR_CLOSED, "the card is closed")

    # -- configuration ------------------------------------------------------------
    def _refuse_if_unsupported(self, name: str) -> None:
        if name in self.unsupported:
            raise SimulatedHILError(UNSUPPORTED_CODES[name], f"The hil_{name} function is not supported by this "
                                    "particular card.")  # fmt: skip

    def set_analog_output_ranges(self, channels: Any, num_channels: int, minimums: Any, maximums: Any) -> None:
        """Set the analog outputs' ranges, V."""
        self._require_open()
        self._refuse_if_unsupported("set_analog_output_ranges")
        chs = check_channels("analog output channels", channels, num_channels, self.ANALOG_OUTPUTS)
        lo = check_buffer("minimums", minimums, "float64", num_channels)
        hi = check_buffer("maximums", maximums, "float64", num_channels)
        for c, a, b in zip(chs, lo, hi, strict=False):
            if not (-AMPLIFIER_LIMIT <= a < b <= AMPLIFIER_LIMIT):
                raise SimulatedHILError(ERR_INVALID, f"analog output range [{a}, {b}] V; the Aero takes [-24, 24]")
            self._ranges[c] = (float(a), float(b))
        self._event("set_analog_output_ranges", channels=chs, ranges=[self._ranges[c] for c in chs])

    def set_digital_directions(self, input_channels: Any, num_input_channels: int, output_channels: Any,
                               num_output_channels: int) -> None:  # fmt: skip
        """Make digital lines inputs or outputs (the amplifier enables are outputs)."""
        self._require_open()
        ins = check_channels("digital inputs", input_channels, num_input_channels, self.DIGITAL_OUTPUTS)
        outs = check_channels("digital outputs", output_channels, num_output_channels, self.DIGITAL_OUTPUTS)
        self._outputs.difference_update(ins)
        self._outputs.update(outs)
        self._event("set_digital_directions", inputs=ins, outputs=outs)

    def set_encoder_quadrature_mode(self, channels: Any, num_channels: int, modes: Any) -> None:
        """Set the encoders' quadrature mode (the Aero's: 4x)."""
        self._require_open()
        self._refuse_if_unsupported("set_encoder_quadrature_mode")
        chs = check_channels("encoder channels", channels, num_channels, self.ENCODERS)
        m = [int(v) for v in check_buffer("modes", modes, "int32", num_channels)[:num_channels]]
        if any(v not in (0, 1, 2, 4) for v in m):
            raise SimulatedHILError(ERR_INVALID, f"quadrature modes {m}; allowed 0, 1, 2, 4")
        self._event("set_encoder_quadrature_mode", channels=chs, modes=m)

    # -- immediate I/O ------------------------------------------------------------
    def _write(self, kind: str, channels: Any, n: int, buffer: Any) -> None:
        self._require_open()
        self._catch_up()
        valid = {"analog": self.ANALOG_OUTPUTS, "digital": self.DIGITAL_OUTPUTS, "other": self.OTHER_OUTPUTS}[kind]
        chs = check_channels(f"{kind} output channels", channels, n, valid)
        raw = check_buffer(f"{kind} buffer", buffer, "int8" if kind == "digital" else "float64", n)[:n]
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
        chs = check_channels(f"{kind} channels", channels, n, valid)
        out = check_buffer(f"{kind} buffer", buffer, element, n, writable=True)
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
                       lambda ch, sample: max(-2.0, min(2.0, self._motor_outputs()[ch] / ARMATURE_OHMS)))  # fmt: skip

    def set_encoder_counts(self, channels: Any, num_channels: int, counts: Any) -> None:
        """Make the encoders read ``counts`` (int32) now."""
        self._require_open()
        self._catch_up()
        chs = check_channels("encoder channels", channels, num_channels, self.ENCODERS)
        vals = check_buffer("counts", counts, "int32", num_channels)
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
            "encoders": check_channels("encoder channels", encoder_channels, num_encoder_channels, self.ENCODERS),
            "others": check_channels("other channels", other_channels, num_other_channels, self.OTHER_INPUTS),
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
        names = {v: k for k, v in self.OVERFLOW_CODES.items()}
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
        enc = check_buffer("encoder buffer", encoder_buffer, "int32", n * ne, writable=True) if ne else None
        oth = check_buffer("other buffer", other_buffer, "float64", n * no, writable=True) if no else None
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
    def _expiration(self, what: str, channels: Any, num_channels: int, values: Any, name: str, dtype: str,
                    outputs: Any) -> tuple[list[int], Any]:  # fmt: skip
        """The checked channels and values of a ``watchdog_set_*_expiration_state`` call."""
        self._require_open()
        chs = check_channels(f"{what} output channels", channels, num_channels, outputs)
        return chs, check_buffer(name, values, dtype, num_channels)

    def watchdog_set_analog_expiration_state(self, channels: Any, num_channels: int, voltages: Any) -> None:
        """Analog outputs (float64, V) the card sets when the watchdog expires."""
        chs, vals = self._expiration("analog", channels, num_channels, voltages, "voltages", "float64",
                                     self.ANALOG_OUTPUTS)  # fmt: skip
        self._wd_analog = {c: float(v) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_analog_expiration_state", values=dict(self._wd_analog))

    def watchdog_set_digital_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """Digital outputs the card sets when the watchdog expires (``DigitalState`` values, int32)."""
        chs, vals = self._expiration("digital", channels, num_channels, states, "states", "int32",
                                     self.DIGITAL_OUTPUTS)  # fmt: skip
        if any(int(v) not in (0, 1, 2, 3) for v in vals[:num_channels]):
            raise SimulatedHILError(ERR_INVALID, "digital expiration states are DigitalState values 0 to 3")
        self._wd_digital = {c: int(v == 1) for c, v in zip(chs, vals, strict=False)}
        self._event("watchdog_set_digital_expiration_state", values=dict(self._wd_digital))

    def watchdog_set_other_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """'Other' outputs (float64; the LED) the card sets when the watchdog expires."""
        chs, vals = self._expiration("other", channels, num_channels, states, "states", "float64",
                                     self.OTHER_OUTPUTS)  # fmt: skip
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
        if self._lock is not None:
            self._lock.close()  # releases the board
            self._lock = None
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
