""":class:`HardwarePlant`: a real Aero (or any card with the HIL API) behind the plant seam."""

from __future__ import annotations

import atexit
import collections
import contextlib
import csv
import io
import math
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from .. import core
from ..backend import Floats
from ..fileio import atomic_write_text
from ..params import AeroParams, Profile, get_profile, validate_dt
from ..task import TASK_WEIGHTS
from ..units import DEG
from .card import HILConstants, open_card
from .config import AMPLIFIER_LIMIT, ARMATURE_OHMS, LED_EXPIRED, LED_RUNNING, LED_STOPPED, HardwareConfig, channels
from .errors import HomingError, SafetyTrip, WatchdogExpired, card_error_text, is_not_supported
from .homing import HomingServo

# ---------------------------------------------------------------------------
# The plant
# ---------------------------------------------------------------------------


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

    Notes
    -----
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
        self._ao, self._do = channels(*cfg.motor_channels), channels(*cfg.enable_channels)
        self._led = None if cfg.led_channels is None else channels(*cfg.led_channels)
        self._enc = channels(cfg.encoder_channel)
        # the rate channel first, then any channels a caller monitors (the wiring check reads them all)
        if cfg.rate_source == "gyro":
            rate_ch, self._rate_scale = cfg.gyro_channel, cfg.gyro_sign
        else:  # counts/s -> rad/s; the velocity counts the way the encoder does
            rate_ch, self._rate_scale = cfg.velocity_channel, cfg.encoder_sign * self._q
        self.monitor_channels = tuple(int(c) for c in monitor if int(c) != rate_ch)
        self._oth = channels(rate_ch, *self.monitor_channels)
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
        #: the optional configuration calls this card refused as not supported (noted, not fatal)
        self.unsupported: list[str] = []
        self._writes: list[tuple[float, float]] | None = None  # the write log inside open_loop()
        self._closed_loop = True  # late periods trip (not in open_loop(), nor while waiting at 0 V)
        self._card = card if card is not None else open_card(cfg)
        virtual = getattr(self._card, "own_clock", None)  # a stand-in card on its own, virtual clock
        if virtual is not None:
            self._clock = virtual  # the host is never late on it
        atexit.register(self.close)
        self._install_sigterm()
        try:
            self._k = HILConstants(self._card)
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

    def reset(self, yaw0: float | None, seed: Any = None) -> None:
        """Re-arm, wait until the yaw is still, home it to ``yaw0`` (rad) and wait again.

        Re-arming clears any watchdog expiry first, so a reset after a host stall, a
        trip or a park always starts cleanly.  ``yaw0=None``: no homing, the yaw starts
        wherever it comes to rest (the identification's programs; a yaw read before a park
        is stale, since a parked Aero coasts on unread).  Raises :class:`HomingError`
        (outputs at 0 V) when the yaw does not come to rest within ``settle_timeout`` or
        does not reach ``yaw0`` within ``homing_timeout``.
        """
        self._require_open()
        self._arm()
        self._wait_still()
        if yaw0 is not None and abs(self._yaw - yaw0) > self.config.homing_tolerance_deg * DEG:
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
            self._check_reversal(u)
            self._write(u)
            if self._writes is not None:  # open loop: when, on the card's time, this voltage took effect
                self._writes.append((self.card_time + max(late, 0.0), u))
            for _ in range(self._n_sub):
                self._sample()
            self.periods += 1
            c = self.config
            if (self._closed_loop and self.periods >= c.min_periods
                    and self.missed_deadlines > c.max_missed_fraction * self.periods):  # fmt: skip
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

    @contextlib.contextmanager
    def open_loop(self) -> Iterator[list[tuple[float, float]]]:
        """An open-loop program: late periods do not trip, and every write is logged with its card time.

        A program that answers nothing it reads (an identification experiment) loses
        nothing when the host is late: the card samples on its own clock into the
        reader's buffer, the host catches up on what is buffered, and the log says which
        voltage was in effect at each sample (:func:`voltage_in_effect`).  Closed-loop runs
        keep the late-period trip: there a late voltage is a different controller.  The
        watchdog, the rate and the reversal trips stay armed.  Yields the log of
        ``(card time of the write, V)``, card times counted as :attr:`card_time` counts.
        """
        log: list[tuple[float, float]] = []
        self._writes, self._closed_loop = log, False
        try:
            yield log
        finally:
            self._writes, self._closed_loop = None, True

    @property
    def card_time(self) -> float:
        """The card time of the last sample read, s since the reader task started."""
        return self._m * self._T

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
        self._strong_sign = 0.0  # sign of the last write at reversal_fraction of the limit or more
        self._reversals: collections.deque[float] = collections.deque()  # card times of the recent reversals

    def _check_reversal(self, u: float) -> None:
        """Trip before writing the reversal that makes ``max_reversals`` within ``reversal_window`` (banging).

        A full reversal from +24 V to -24 V through the Aero 2's 8.4 ohm armature asks for about
        5.7 A, against its amplifier's 2 A peak and 0.5 A continuous.
        """
        c = self.config
        if c.max_reversals == 0 or abs(u) < c.reversal_fraction * c.voltage_limit:
            return
        sign = 1.0 if u > 0 else -1.0
        if self._strong_sign == -sign:
            rev = self._reversals
            rev.append(self._t)
            while rev and rev[0] < self._t - c.reversal_window + 1e-9:
                rev.popleft()
            if len(rev) >= c.max_reversals:
                self._trip(
                    f"the voltage reversed {len(rev)} times within {c.reversal_window:g} s between writes of at "
                    f"least {c.reversal_fraction:.0%} of the {c.voltage_limit:g} V limit: the policy is banging "
                    f"between the limits, and each full reversal asks the amplifier for about "
                    f"{2 * c.voltage_limit / ARMATURE_OHMS:.1f} A (an Aero 2's gives 2 A peak, 0.5 A continuous). "
                    "The stop is set by HardwareConfig.max_reversals (0 turns it off), reversal_fraction and "
                    "reversal_window"
                )
        self._strong_sign = sign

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
        self._optional("set_analog_output_ranges", lambda: card.set_analog_output_ranges(self._ao, 2, -lim, lim))
        card.write_analog(self._ao, 2, np.zeros(2, dtype=np.float64))
        card.set_digital_directions(None, 0, self._do, 2)
        card.write_digital(self._do, 2, np.zeros(2, dtype=np.int8))
        self._optional("set_encoder_quadrature_mode",
                       lambda: card.set_encoder_quadrature_mode(self._enc, 1, np.full(1, k.quadrature_4x,
                                                                                      dtype=np.int32)))  # fmt: skip
        card.set_encoder_counts(self._enc, 1, np.zeros(1, dtype=np.int32))
        self._led_write(LED_STOPPED)

    def _optional(self, name: str, call: Callable[[], Any]) -> None:
        """A configuration call the card may refuse as not supported: noted once, and the card's default kept.

        Quanser's own Aero 2 driver never calls these two; an error other than "not
        supported" is fatal, as is any error from the watchdog, enable and task calls.
        """
        try:
            call()
        except Exception as exc:
            if not is_not_supported(exc):
                raise
            self.unsupported.append(name)
            warnings.warn(f"the card does not support {name} ({card_error_text(exc)}); going on with the card's "
                          "default", RuntimeWarning, stacklevel=3)  # fmt: skip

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
        card.task_set_buffer_overflow_mode(self._task, k.overflow[c.resolved_buffer_overflow])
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
            if abs(enc_rate - gyr) > c.disagreement_deg * DEG:
                self._disagree += self._T
                if self._disagree > c.disagreement_time:
                    self._trip(
                        f"the encoder ({enc_rate / DEG:.1f} deg/s) and the {c.rate_source} rate "
                        f"({gyr / DEG:.1f} deg/s) disagreed by more than {c.disagreement_deg:g} deg/s for "
                        f"{c.disagreement_time:g} s: check the wiring, encoder_sign and gyro_sign "
                        "(halfquad check --hardware finds them)"
                    )
            else:
                self._disagree = 0.0
        fastest = max(abs(rate), abs(enc_rate) if enc_rate is not None else 0.0)
        if fastest > c.max_rate_deg * DEG:
            self._trip(f"the yaw rate reached {fastest / DEG:.0f} deg/s (limit max_rate_deg={c.max_rate_deg:g})")

    def _trip(self, reason: str, kind: type[SafetyTrip] = SafetyTrip) -> None:
        failed = self._quiet_zero()
        self._tripped = reason
        where = ""
        log = self.config.trip_log_path(time.time())
        if log is not None:
            try:
                buf = io.StringIO()
                w = csv.writer(buf)
                w.writerow(["t", "voltage", "yaw", "gyro"])
                w.writerows([f"{t:.6f}", f"{u:.6g}", f"{y:.10g}", f"{g:.10g}"] for t, u, y, g in self._recent)
                atomic_write_text(log, buf.getvalue())
                where = f"; the last {len(self._recent)} samples are in {log}"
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

    def _wait_still(self) -> None:
        """0 V until the yaw rate stays below ``still_rate_deg`` and the yaw within 3 counts for ``still_time``."""
        closed, self._closed_loop = self._closed_loop, False  # 0 V answers nothing: a late period costs nothing
        try:
            self._settle()
        finally:
            self._closed_loop = closed

    def _settle(self) -> None:
        c = self.config
        t, held, anchor = 0.0, 0.0, self._yaw
        while held < c.still_time:
            self.apply(0.0)
            t += self.dt
            if abs(self._rate) < c.still_rate_deg * DEG and abs(self._yaw - anchor) <= 3 * self._q:
                held += self.dt
            else:
                held, anchor = 0.0, self._yaw
            if t > c.settle_timeout:
                self._quiet_zero()
                raise HomingError(
                    f"the yaw did not come to rest within settle_timeout={c.settle_timeout:g} s "
                    f"(rate {self._rate / DEG:.1f} deg/s); outputs set to 0 V"
                )

    def _home(self, target: float) -> None:
        """Bring the yaw to ``target`` with the homing policy, bounded in time and voltage."""
        c = self.config
        policy = self.homing if self.homing is not None else HomingServo(self._params, self.dt)
        vh = min(c.homing_voltage, c.voltage_limit)

        def hold(voltage: float) -> tuple[float, float, float, float]:  # within the homing's voltage
            u = self.apply(max(-vh, min(vh, voltage)))
            return u, self._yaw, self._rate, self._yaw

        # the environment's own period, towards a fixed target: its observation and integral
        track, obs = core.start(target, self._yaw, self._rate, self._yaw, Floats)
        state, t, held = None, 0.0, 0.0
        start = np.ones(1, dtype=bool)
        while held < c.still_time:
            action, state = policy.predict(obs[None, :], state=state, episode_start=start, deterministic=True)
            start = np.zeros(1, dtype=bool)
            a = float(np.asarray(action, dtype=float).reshape(-1)[0])
            track, obs, *_ = core.period(
                track,
                target,
                False,
                a if math.isfinite(a) else 0.0,
                hold,
                self._params.voltage_limit,
                self.dt,
                TASK_WEIGHTS,
                Floats,
            )
            e = target - self._yaw
            t += self.dt
            near = abs(e) <= c.homing_tolerance_deg * DEG and abs(self._rate) < c.still_rate_deg * DEG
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
