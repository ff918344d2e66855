""":class:`SimulatedHIL`: a Quanser HIL card with a simulated Aero 2 behind it, as strict as Quanser's wrapper.

Only the tests and the CLI's ``--simulated-card`` import it; the package sees a card through its HIL API alone."""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Collection
from dataclasses import replace
from typing import Any

import numpy as np

from .. import sensors
from ..deprecation import renamed
from ..params import AeroParams, Profile, get_profile
from ..plant import SimulatedPlant
from .card_record import CardRecord
from .config import AERO2, AMPLIFIER_LIMIT, ARMATURE_OHMS, CARDS, HardwareConfig, card_description, card_types
from .simulated_watchdog import SimulatedWatchdog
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

#: the window of the simulated encoder velocity's count difference, s (``SimulatedHIL(velocity_window=...)``'s default)
VELOCITY_WINDOW = 0.02


class SimulatedHIL(SimulatedWatchdog, CardRecord):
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
    virtual_clock : bool
        ``False`` (default): ``task_read`` waits for the wall clock.  ``True``: a virtual
        clock; ``task_read`` returns at once and time advances one sample per read (the
        command line's ``--virtual-clock``).
    wiring : HardwareConfig
        How the Aero is really wired (the Aero 2 defaults): which motor sign turns the
        yaw which way, which gyro axis is yaw and its sign, the encoder's direction.  A
        plant opened with another configuration sees the consequences.
    card_log : str, optional
        Where :meth:`close` writes the card's record as JSON (atomically; the command
        line's ``--card-log``).
    faults : collection of str, optional
        ``"dead_encoder"``: the yaw encoder never counts (nor does its velocity).
    unsupported : collection of str, optional
        Optional configuration calls this card refuses as "not supported by this
        particular card" (Quanser's codes, :data:`UNSUPPORTED_CODES`):
        ``set_analog_output_ranges``, ``set_encoder_quadrature_mode``.
    realtime, record_path
        Deprecated names of ``not virtual_clock`` and ``card_log`` (for one release).
    velocity_window : float, optional
        The window of the encoder velocity's count difference, s (e.g.
        :data:`VELOCITY_WINDOW`, 20 ms): the yaw encoder's velocity channel then reads the
        counts gained over that window, per second, so it is quantised to one count per
        window and lags by half of it.  Quanser does not publish its cards' velocity
        filter; this is the simplest one a card computes from its counts, and the
        default.  ``None``: the true rate, in counts/s (no card reads that).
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
    #: the card types it stands in for, as the package ships them (it reads :data:`~.config.CARDS` itself)
    CARD_TYPES = tuple(c.card_type for c in CARDS.values())

    def __init__(
        self,
        card_type: str = AERO2.card_type,
        card_identifier: str = "0",
        *,
        profile: str | Profile | AeroParams = "lab",
        seed: int = 0,
        virtual_clock: bool = False,
        wiring: HardwareConfig | None = None,
        card_log: str | None = None,
        faults: Collection[str] = (),
        read_latency: float = 0.0,
        unsupported: Collection[str] = (),
        exclusive: bool = False,
        velocity_window: float | None = VELOCITY_WINDOW,
        realtime: bool | None = None,
        record_path: str | None = None,
    ) -> None:
        if realtime is not None:
            virtual_clock = not renamed("SimulatedHIL(realtime=)", "virtual_clock=not realtime", realtime)
        if record_path is not None:
            card_log = renamed("SimulatedHIL(record_path=)", "card_log=", record_path)
        self.card_type, self.card_identifier = str(card_type), str(card_identifier)
        try:  # the device's card type and channel map
            self.map = card_description(self.card_type)
        except ValueError:
            raise SimulatedHILError(ERR_CARD, f"unknown card type {card_type!r}; this card is {card_types()}") from None
        self.virtual_twin = "@tcpip://" in self.card_identifier
        if self.virtual_twin and not self.map.qlabs_twin:
            twins = [f"{c.card_type} ({c.device})" for c in CARDS.values() if c.qlabs_twin]
            raise SimulatedHILError(ERR_CARD, f"QLabs has no virtual {self.map.device}: card type {twins}")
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
        #: whether the card runs on a virtual clock (else the wall clock)
        self.virtual_clock = bool(virtual_clock)
        #: where :meth:`close` writes the card's record, if anywhere
        self.card_log = card_log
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
        self._start_record()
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
        return {
            "clock0": self.HARDWARE_CLOCK_0,
            "infinite": self.INFINITE,
            "overflow": dict(self.OVERFLOW_CODES),
            "digital_low": self.DIGITAL_STATE_LOW,
            "quadrature_4x": self.ENCODER_QUADRATURE_4X,
        }

    @property
    def own_clock(self) -> Callable[[], float] | None:
        """The card's own clock on a virtual clock (the host is never late on it); ``None`` in real time."""
        return self.now if self.virtual_clock else None

    def now(self) -> float:
        """Card time, s since the card was opened (virtual or wall clock)."""
        return self._vnow if self.virtual_clock else time.monotonic() - self._wall0

    def advance(self, seconds: float) -> None:
        """Virtual clock only: let ``seconds`` pass with no call from the host (a hung process)."""
        if not self.virtual_clock:
            raise RuntimeError("advance() is for the virtual clock (virtual_clock=True)")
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
            self._event(
                "watchdog_expired",
                t=wd["expired_at"],
                analog=dict(self.analog),
                digital=dict(self.digital),
                other=dict(self.other),
            )

    def _raw_counts(self, enc: float) -> int:
        """The yaw encoder's counts for an encoder angle, as wired (0 from a dead encoder)."""
        return 0 if "dead_encoder" in self.faults else int(round(self.wiring.encoder_sign * enc / self._q))

    def _count_velocity(self, period: float) -> None:
        """The yaw encoder's velocity as a card computes it: a count difference over ``velocity_window``, per second.

        Quantised to one count per window (20 ms by default: 50 counts/s, 0.077 rad/s) and
        as noisy as the counts are, half a window late; it reads nothing of the true rate.
        """
        if self._counts is None:  # the true rate, in counts/s
            self._velocity = (
                0.0
                if "dead_encoder" in self.faults
                else (self.wiring.encoder_sign * float(self._plant.state.omega) / self._q)
            )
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
        w, d = self.wiring, self.map
        if ch in d.gyro:
            if ch == w.gyro_channel:
                return w.gyro_sign * gyro
            return float(self._axes_rng.normal(0.0, self.params.gyro_noise_std))  # pitch and roll: at rest
        if ch in d.accelerometer:
            return -9.81 if ch == d.accelerometer[2] else 0.0  # level: gravity on z only
        if ch == d.velocities[0] + w.encoder_channel:  # the yaw encoder's velocity, counts/s
            return velocity
        if ch in d.velocities[:2]:  # rotor speed, counts/s (2048 counts/rev): about 19 rad/s per V
            v = self._motor_outputs()[d.velocities.index(ch)]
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
            raise SimulatedHILError(
                UNSUPPORTED_CODES[name], f"The hil_{name} function is not supported by this particular card."
            )

    def set_analog_output_ranges(self, channels: Any, num_channels: int, minimums: Any, maximums: Any) -> None:
        """Set the analog outputs' ranges, V."""
        self._require_open()
        self._refuse_if_unsupported("set_analog_output_ranges")
        chs = check_channels("analog output channels", channels, num_channels, self.map.analog_outputs)
        lo = check_buffer("minimums", minimums, "float64", num_channels)
        hi = check_buffer("maximums", maximums, "float64", num_channels)
        for c, a, b in zip(chs, lo, hi, strict=False):
            if not (-AMPLIFIER_LIMIT <= a < b <= AMPLIFIER_LIMIT):
                raise SimulatedHILError(ERR_INVALID, f"analog output range [{a}, {b}] V; the Aero takes [-24, 24]")
            self._ranges[c] = (float(a), float(b))
        self._event("set_analog_output_ranges", channels=chs, ranges=[self._ranges[c] for c in chs])

    def set_digital_directions(
        self, input_channels: Any, num_input_channels: int, output_channels: Any, num_output_channels: int
    ) -> None:
        """Make digital lines inputs or outputs (the amplifier enables are outputs)."""
        self._require_open()
        ins = check_channels("digital inputs", input_channels, num_input_channels, self.map.digital_outputs)
        outs = check_channels("digital outputs", output_channels, num_output_channels, self.map.digital_outputs)
        self._outputs.difference_update(ins)
        self._outputs.update(outs)
        self._event("set_digital_directions", inputs=ins, outputs=outs)

    def set_encoder_quadrature_mode(self, channels: Any, num_channels: int, modes: Any) -> None:
        """Set the encoders' quadrature mode (the Aero's: 4x)."""
        self._require_open()
        self._refuse_if_unsupported("set_encoder_quadrature_mode")
        chs = check_channels("encoder channels", channels, num_channels, self.map.encoders)
        m = [int(v) for v in check_buffer("modes", modes, "int32", num_channels)[:num_channels]]
        if any(v not in (0, 1, 2, 4) for v in m):
            raise SimulatedHILError(ERR_INVALID, f"quadrature modes {m}; allowed 0, 1, 2, 4")
        self._event("set_encoder_quadrature_mode", channels=chs, modes=m)

    # -- immediate I/O ------------------------------------------------------------
    def _write(self, kind: str, channels: Any, n: int, buffer: Any) -> None:
        self._require_open()
        self._catch_up()
        valid = {
            "analog": self.map.analog_outputs,
            "digital": self.map.digital_outputs,
            "other": self.map.other_outputs,
        }[kind]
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

    def _read_now(
        self,
        kind: str,
        channels: Any,
        n: int,
        buffer: Any,
        valid: tuple[int, ...],
        element: str,
        value: Callable[[int, tuple[float, int, float, float]], float],
    ) -> None:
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
        self._read_now(
            "encoder",
            channels,
            num_channels,
            buffer,
            self.map.encoders,
            "int32",
            lambda ch, sample: self._encoder_counts(ch, sample[1]),
        )

    def read_other(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read 'other' inputs now (float64): gyro, accelerometer, encoder velocities."""
        self._read_now("other", channels, num_channels, buffer, self.map.other_inputs, "float64", self._other_value)

    def read_analog(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read the motor currents now, A (float64): the voltage over the 8.4 ohm armature, at most 2 A."""
        self._read_now(
            "analog input",
            channels,
            num_channels,
            buffer,
            self.map.analog_outputs,
            "float64",
            lambda ch, sample: max(-2.0, min(2.0, self._motor_outputs()[ch] / ARMATURE_OHMS)),
        )

    def set_encoder_counts(self, channels: Any, num_channels: int, counts: Any) -> None:
        """Make the encoders read ``counts`` (int32) now."""
        self._require_open()
        self._catch_up()
        chs = check_channels("encoder channels", channels, num_channels, self.map.encoders)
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
            "encoders": check_channels("encoder channels", encoder_channels, num_encoder_channels, self.map.encoders),
            "others": check_channels("other channels", other_channels, num_other_channels, self.map.other_inputs),
            "running": False,
            "overflow": False,
            "mode": "error",  # Quanser's default
        }
        self._event(
            "task_create_reader",
            buffer=int(samples_in_buffer),
            encoders=self._task["encoders"],
            others=self._task["others"],
        )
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

    def task_read(
        self,
        task: Any,
        num_samples: int,
        analog_buffer: Any,
        encoder_buffer: Any,
        digital_buffer: Any,
        other_buffer: Any,
    ) -> int:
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
                if not self.virtual_clock:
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
                if not self.virtual_clock:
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
    def is_valid(self) -> bool:
        """True while open."""
        return not self.closed

    def close(self) -> None:
        """Close the card; writes the record to ``card_log`` if given."""
        if self.closed:
            return
        self._catch_up()
        self._event("close")
        self.closed = True
        if self._lock is not None:
            self._lock.close()  # releases the board
            self._lock = None
        if self.card_log:
            self.save_record(self.card_log)
