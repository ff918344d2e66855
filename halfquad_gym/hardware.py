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
import contextlib
import csv
import io
import json
import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, Unpack

import numpy as np

from .env import HalfQuadYawEnv
from .fileio import atomic_write_text
from .params import AeroParams, Profile, get_profile, validate_dt
from .plant import SimulatedPlant
from .task import INTEGRAL_BOUND, OBS, OBS_NAMES, EnvKwargs, setpoint_moved

__all__ = [
    "HardwareConfig",
    "HardwarePlant",
    "HalfQuadYawHardwareEnv",
    "SimulatedHIL",
    "HomingServo",
    "HardwareUnavailable",
    "SafetyTrip",
    "HomingError",
    "HIL_INSTALL",
    "open_card",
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


class HardwareUnavailable(RuntimeError):
    """Quanser's HIL API is not installed (see :data:`HIL_INSTALL`)."""


class SafetyTrip(RuntimeError):
    """A safety limit tripped: the outputs are at 0 V, the amplifiers off, the log on disk."""


class HomingError(RuntimeError):
    """The reset could not bring the yaw to rest at the episode's initial yaw in time."""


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
    gyro_channel: int = _field(3002, "'other' input of the yaw rate, rad/s")
    gyro_sign: float = _field(1.0, "+1 when the gyro reads positive yaw rates as positive")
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
        for name in ("encoder_channel", "gyro_channel"):
            if not _is_channel(getattr(self, name)):
                raise bad(name, "a non-negative integer channel")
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


def _is_channel(c: Any) -> bool:
    return bool(isinstance(c, (int, np.integer)) and not isinstance(c, bool) and c >= 0)


def _channels(*chs: int) -> np.ndarray:
    return np.array(chs, dtype=np.uint32)


# ---------------------------------------------------------------------------
# Opening a card
# ---------------------------------------------------------------------------


def _quanser() -> Any:
    """``quanser.hardware``, or :class:`HardwareUnavailable` with the install instructions."""
    try:
        import quanser.hardware as qh
    except ImportError:
        raise HardwareUnavailable(HIL_INSTALL) from None
    return qh


def open_card(config: HardwareConfig) -> Any:
    """Open the real card named by ``config`` (``HIL(card, board)``)."""
    qh = _quanser()
    try:
        return qh.HIL(config.card, config.board)
    except qh.HILError as exc:
        msg = exc.get_error_message() if hasattr(exc, "get_error_message") else str(exc)
        raise RuntimeError(
            f"cannot open the HIL card {config.card!r} board {config.board!r}: {msg}. Is the Aero connected and "
            "powered, and is the card type right (Aero 2: quanser_aero2_usb, Aero 1: quanser_aero_usb)?"
        ) from None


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
        self._enc, self._oth = _channels(cfg.encoder_channel), _channels(cfg.gyro_channel)
        self._enc_buf = np.zeros(1, dtype=np.int32)
        self._oth_buf = np.zeros(1, dtype=np.float64)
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
            self._card.set_encoder_counts(self._enc, 1, np.zeros(1, dtype=np.int32))
            self._arm()
        except BaseException:
            self.close()
            raise

    # -- the Plant protocol -------------------------------------------------
    @property
    def params(self) -> AeroParams:
        """The nominal model with the configured voltage limit and encoder."""
        return self._params

    def reset(self, yaw0: float, rng: np.random.Generator | None = None) -> None:
        """Re-arm, wait until the yaw is still, home it to ``yaw0`` (rad) and wait again.

        Raises :class:`HomingError` (outputs at 0 V) when the yaw does not come to rest
        within ``settle_timeout`` or does not reach ``yaw0`` within ``homing_timeout``.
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
        """Encoder yaw (rad, 0 where the plant was opened) and gyro rate (rad/s) of the last sample."""
        return self._yaw, self._rate

    def truth(self) -> None:
        """Unknown on hardware."""
        return None

    def stop_motors(self) -> None:
        """Write 0 V now (the end of an episode); the amplifiers stay enabled until close or expiry."""
        if self._card is not None and not self._closed:
            self._quiet_zero(disable=False)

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
        """0 V, amplifiers off, stop and delete the task, stop the watchdog, close the card (idempotent)."""
        if self._closed:
            return
        self._closed = True
        card = self._card
        errors: list[str] = []
        interrupted: list[BaseException] = []

        def attempt(what: str, fn: Callable[[], Any]) -> None:
            try:
                fn()
            except Exception as exc:  # every step runs, whatever the one before did
                errors.append(f"{what}: {exc}")
            except BaseException as exc:  # a second Ctrl-C: finish closing first, then raise it
                interrupted.append(exc)
                errors.append(f"{what}: interrupted")

        if card is not None:
            if _expired(card):  # the card already zeroed the outputs; unlock them to write the zeros ourselves
                attempt("stop watchdog", card.watchdog_stop)
                attempt("clear watchdog", card.watchdog_clear)
            attempt("write 0 V", lambda: card.write_analog(self._ao, 2, np.zeros(2)))
            attempt("disable amplifiers", lambda: card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8)))
            if self._task is not None:
                task = self._task
                attempt("stop task", lambda: card.task_stop(task))
                attempt("delete task", lambda: card.task_delete(task))
                self._task = None
            attempt("stop watchdog", card.watchdog_stop)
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

    def _arm(self) -> None:
        """Known outputs, a fresh watchdog, a fresh reader task, amplifiers on, one sample read."""
        card, c = self._card, self.config
        card.write_analog(self._ao, 2, np.zeros(2))
        card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
        if self._task is not None:
            card.task_stop(self._task)
            card.task_delete(self._task)
            self._task = None
        card.watchdog_stop()
        if _expired(card):
            card.watchdog_clear()
        card.watchdog_set_analog_expiration_state(self._ao, 2, np.zeros(2))
        # expiration states are DigitalState values (a C enum, int32): 0 = DIGITAL_STATE_LOW, amplifiers off
        card.watchdog_set_digital_expiration_state(self._do, 2, np.zeros(2, dtype=np.int32))
        card.watchdog_start(c.watchdog_timeout)
        self._task = card.task_create_reader(int(c.sample_rate), None, 0, self._enc, 1, None, 0, self._oth, 1)
        card.task_start(self._task, _hardware_clock_0(card), c.sample_rate, _infinite(card))
        self._tripped = None
        self._m = -1
        self._t0 = math.inf
        self._win_yaw.clear()
        self._win_gyro.clear()
        self._disagree = 0.0
        self._sample()
        card.write_digital(self._do, 2, np.ones(2, dtype=np.int8))
        self._u = 0.0

    def _write(self, u: float) -> None:
        self._card.write_analog(self._ao, 2, self._signs * u)
        self._u = u

    def _sample(self) -> None:
        """Read one sample (blocking until it is due), reload the watchdog, check the limits."""
        card, c = self._card, self.config
        card.task_read(self._task, 1, None, self._enc_buf, None, self._oth_buf)
        now = self._clock()
        self._m += 1
        self._t0 = min(self._t0, now - self._m * self._T)
        card.watchdog_reload()
        yaw = c.encoder_sign * float(self._enc_buf[0]) * self._q
        rate = c.gyro_sign * float(self._oth_buf[0])
        self._t = self._m * self._T
        self._yaw, self._rate = yaw, rate
        self._recent.append((self._t, self._u, yaw, rate))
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
                        f"the encoder ({enc_rate / _DEG:.1f} deg/s) and the gyro ({gyr / _DEG:.1f} deg/s) disagreed "
                        f"by more than {c.disagreement_deg:g} deg/s for {c.disagreement_time:g} s: check the wiring, "
                        "encoder_sign and gyro_sign"
                    )
            else:
                self._disagree = 0.0
        fastest = max(abs(rate), abs(enc_rate) if enc_rate is not None else 0.0)
        if fastest > c.max_rate_deg * _DEG:
            self._trip(f"the yaw rate reached {fastest / _DEG:.0f} deg/s (limit max_rate_deg={c.max_rate_deg:g})")

    def _trip(self, reason: str) -> None:
        self._quiet_zero()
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
        raise SafetyTrip(f"safety trip: {reason}. Outputs set to 0 V and amplifiers off{where}")

    def _quiet_zero(self, disable: bool = True) -> None:
        """0 V (and amplifiers off), whatever state the card is in."""
        with contextlib.suppress(Exception):
            self._card.write_analog(self._ao, 2, np.zeros(2))
        if disable:
            with contextlib.suppress(Exception):
                self._card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
        self._u = 0.0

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


def _hardware_clock_0(card: Any) -> Any:
    if isinstance(card, SimulatedHIL):
        return SimulatedHIL.HARDWARE_CLOCK_0
    return _quanser().Clock.HARDWARE_CLOCK_0


def _infinite(card: Any) -> Any:
    return type(card).INFINITE


# ---------------------------------------------------------------------------
# The simulated card
# ---------------------------------------------------------------------------


class SimulatedHILError(RuntimeError):
    """What the simulated card raises where the real one raises ``HILError``."""


class SimulatedHIL:
    """A Quanser HIL card with a simulated Aero behind it (the calls :class:`HardwarePlant` uses).

    Parameters
    ----------
    card_type, card_identifier : str
        As for ``HIL(card_type, card_identifier)`` (recorded only).
    profile : str, Profile or AeroParams
        The simulated Aero (``lab`` by default; a randomised profile draws one plant).
    seed : int
        Seed of that draw and of the gyro's bias and noise.
    realtime : bool
        ``True`` (default): ``task_read`` waits for the wall clock.  ``False``: a virtual
        clock; ``task_read`` returns at once and time advances one sample per read.
    wiring : HardwareConfig
        How the Aero is wired to the card (the Aero 2 defaults).  A plant opened with
        another configuration sees the consequences (e.g. a wrong gyro sign).
    record_path : str, optional
        Where :meth:`close` writes the card's record as JSON (atomically).

    The record (:meth:`record`) holds every write with its card time, the watchdog's
    events (start, reloads, expiry, stop, clear), the task's events and, per sample,
    the voltage the motors saw and the true yaw.
    """

    INFINITE = -1
    HARDWARE_CLOCK_0 = 0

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
    ) -> None:
        self.wiring = wiring if wiring is not None else HardwareConfig()
        self.card_type, self.card_identifier = str(card_type), str(card_identifier)
        prof = Profile("card", profile) if isinstance(profile, AeroParams) else get_profile(profile)
        self._rng = np.random.default_rng(seed)
        self.params = prof.sample(self._rng)
        self.realtime = bool(realtime)
        self.record_path = record_path
        self._q = 2.0 * math.pi / self.wiring.counts_per_rev
        self._plant = self._new_plant(1.0 / self.wiring.sample_rate)
        self._plant.reset(0.0, self._rng)
        self._t = 0.0  # simulated time, s
        self._wall0 = time.monotonic()
        self._vnow = 0.0
        self.analog: dict[int, float] = {}
        self.digital: dict[int, int] = {}
        self._enc_offset: dict[int, int] = {}
        self.watchdog: dict[str, Any] = dict(
            armed=False, timeout=None, last_reload=0.0, expired=False, expired_at=None, reloads=0, max_reload_gap=0.0
        )
        self._wd_analog: dict[int, float] = {}
        self._wd_digital: dict[int, int] = {}
        self._task: dict[str, Any] | None = None
        self._queue: collections.deque[tuple[int, float]] = collections.deque()
        # compact (array) records: a long run holds no per-write Python objects for the GC to scan
        self.writes: dict[str, array.array] = {"analog": array.array("d"), "digital": array.array("d")}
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
        volts = [
            self.analog.get(ch, 0.0) if self.digital.get(en, 0) else 0.0
            for ch, en in zip(w.motor_channels, w.enable_channels, strict=True)
        ]
        return 0.5 * (w.motor_signs[0] * volts[0] + w.motor_signs[1] * volts[1])

    def _catch_up(self) -> None:
        """Advance the physics to now, sample by sample, with the outputs held (and the watchdog on guard)."""
        now = self.now()
        period = self._plant.dt
        while self._t + period <= now + 1e-12:
            self._check_watchdog(self._t)
            u = self._motor_voltage()
            self._plant.apply(u)
            self._t += period
            self._check_watchdog(self._t)
            if self._task is not None and self._task["running"]:
                self._queue.append(self._read_sensors())
                if len(self._queue) > self._task["buffer"]:
                    self._task["overflow"] = True
            s = self.samples
            s["t"].append(self._t)
            s["voltage"].append(u)
            s["yaw"].append(float(self._plant.state.psi))

    def _check_watchdog(self, t: float) -> None:
        wd = self.watchdog
        if wd["armed"] and not wd["expired"] and t >= wd["last_reload"] + wd["timeout"] - 1e-12:
            wd["expired"], wd["expired_at"] = True, wd["last_reload"] + wd["timeout"]
            self.analog.update(self._wd_analog)
            self.digital.update(self._wd_digital)
            self._event("watchdog_expired", t=wd["expired_at"], analog=dict(self.analog), digital=dict(self.digital))

    def _read_sensors(self) -> tuple[int, float]:
        enc, gyro = self._plant.measure()
        return int(round(enc / self._q)), float(gyro)

    def _event(self, name: str, **detail: Any) -> None:
        self.events.append({"t": detail.pop("t", self.now()), "event": name, **detail})

    def _require_open(self) -> None:
        if self.closed:
            raise SimulatedHILError("the card is closed")

    # -- immediate I/O ------------------------------------------------------------
    def _write(self, kind: str, channels: Any, n: int, buffer: Any, cast: Callable[[Any], Any]) -> None:
        self._require_open()
        self._catch_up()
        chs = [int(c) for c in np.asarray(channels)[:n]]
        vals = [cast(v) for v in np.asarray(buffer)[:n]]
        if self.watchdog["expired"]:
            self._event("write_refused", kind=kind, channels=chs, values=vals)
            raise SimulatedHILError("the watchdog has expired: outputs are locked until watchdog_clear()")
        (self.analog if kind == "analog" else self.digital).update(zip(chs, vals, strict=True))
        # one row per write: time, then (channel, value) per channel
        self.writes[kind].extend([self.now(), float(len(chs)), *(x for cv in zip(chs, vals, strict=True) for x in cv)])

    def write_analog(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Set analog outputs, V."""
        self._write("analog", channels, num_channels, buffer, float)

    def write_digital(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Set digital outputs (0 or 1)."""
        self._write("digital", channels, num_channels, buffer, lambda v: int(bool(v)))

    def _encoder_counts(self, ch: int, raw: int) -> int:
        return (raw if ch == self.wiring.encoder_channel else 0) + self._enc_offset.get(ch, 0)

    def read_encoder(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read encoder counts now."""
        self._require_open()
        self._catch_up()
        raw, _ = self._read_sensors()
        for i, ch in enumerate(np.asarray(channels)[:num_channels]):
            buffer[i] = self._encoder_counts(int(ch), raw)

    def read_other(self, channels: Any, num_channels: int, buffer: Any) -> None:
        """Read 'other' channels now (the gyro's yaw rate, rad/s, on the wiring's channel)."""
        self._require_open()
        self._catch_up()
        _, gyro = self._read_sensors()
        for i, ch in enumerate(np.asarray(channels)[:num_channels]):
            buffer[i] = gyro if int(ch) == self.wiring.gyro_channel else 0.0

    def set_encoder_counts(self, channels: Any, num_channels: int, counts: Any) -> None:
        """Make the encoders read ``counts`` now."""
        self._require_open()
        self._catch_up()
        raw, _ = self._read_sensors()
        for ch, c in zip(np.asarray(channels)[:num_channels], np.asarray(counts)[:num_channels], strict=True):
            ch = int(ch)
            self._enc_offset[ch] = int(c) - (raw if ch == self.wiring.encoder_channel else 0)
        self._event("set_encoder_counts", channels=[int(c) for c in np.asarray(channels)[:num_channels]])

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
        """A reader task over encoder and 'other' channels (analog and digital inputs: none on this card)."""
        self._require_open()
        if num_analog_channels or num_digital_channels:
            raise SimulatedHILError("the simulated card's reader reads encoder and other channels only")
        self._task = {
            "buffer": int(samples_in_buffer),
            "encoders": [int(c) for c in np.asarray(encoder_channels)[:num_encoder_channels]],
            "others": [int(c) for c in np.asarray(other_channels)[:num_other_channels]],
            "running": False,
            "overflow": False,
        }
        self._event("task_create_reader", buffer=int(samples_in_buffer))
        return self._task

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
        self._queue.clear()
        self._queue.append(self._read_sensors())
        self._event("task_start", clock=int(clock), frequency=float(frequency))

    def task_read(self, task: Any, num_samples: int, analog_buffer: Any, encoder_buffer: Any,
                  digital_buffer: Any, other_buffer: Any) -> int:  # fmt: skip
        """The next ``num_samples`` samples, waiting for them (the loop's pace)."""
        self._require_open()
        task = self._known(task)
        if not task["running"]:
            raise SimulatedHILError("task_read on a task that is not running")
        for k in range(int(num_samples)):
            self._catch_up()
            while not self._queue:
                due = self._t + self._plant.dt
                if self.realtime:
                    time.sleep(max(0.0, due - self.now()))
                else:
                    self._vnow = max(self._vnow, due)
                self._catch_up()
            if task["overflow"]:
                raise SimulatedHILError("the task's buffer overflowed: samples were not read in time")
            raw, gyro = self._queue.popleft()
            for i, ch in enumerate(task["encoders"]):
                encoder_buffer[k * len(task["encoders"]) + i] = self._encoder_counts(ch, raw)
            for i, ch in enumerate(task["others"]):
                other_buffer[k * len(task["others"]) + i] = gyro if ch == self.wiring.gyro_channel else 0.0
        return int(num_samples)

    def _known(self, task: Any) -> dict[str, Any]:
        if self._task is None or task is not self._task:
            raise SimulatedHILError("unknown task (created by task_create_reader, not deleted)")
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
        """Analog outputs the card sets when the watchdog expires."""
        self._require_open()
        chs, vals = np.asarray(channels)[:num_channels], np.asarray(voltages)[:num_channels]
        self._wd_analog = {int(c): float(v) for c, v in zip(chs, vals, strict=True)}

    def watchdog_set_digital_expiration_state(self, channels: Any, num_channels: int, states: Any) -> None:
        """Digital outputs the card sets when the watchdog expires."""
        self._require_open()
        chs, vals = np.asarray(channels)[:num_channels], np.asarray(states)[:num_channels]
        self._wd_digital = {int(c): int(bool(v)) for c, v in zip(chs, vals, strict=True)}

    def watchdog_start(self, timeout: float) -> None:
        """Arm the watchdog: it expires ``timeout`` s after the last reload."""
        self._require_open()
        self._catch_up()
        wd = self.watchdog
        wd.update(armed=True, timeout=float(timeout), last_reload=self.now(), expired=False)
        self._event("watchdog_start", timeout=float(timeout), analog=dict(self._wd_analog),
                    digital=dict(self._wd_digital))  # fmt: skip

    def watchdog_reload(self) -> bool:
        """Reload the watchdog; False if it had already expired."""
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
        """Disarm the watchdog."""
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
            "motor_voltage": self._motor_voltage(),
            "task": None if self._task is None else {"running": self._task["running"]},
            "watchdog": dict(self.watchdog),
            "writes": {k: self.write_rows(k) for k in self.writes},
            "events": self.events,
            "samples": {k: v.tolist() for k, v in self.samples.items()},
            "params": self.params.to_dict(),
        }

    def write_rows(self, kind: str = "analog") -> list[dict[str, Any]]:
        """Every ``analog`` or ``digital`` write: ``{"t", "channels", "values"}``, in order."""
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
        if out[3]:
            self.hardware.stop_motors()
        return out
