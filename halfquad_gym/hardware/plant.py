""":class:`HardwarePlant`: a real Aero (or any card with the HIL API) behind the plant seam."""

from __future__ import annotations

import atexit
import contextlib
import math
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from ..params import AeroParams, Profile, get_profile, validate_dt
from ..units import DEG
from .card import HILConstants, open_card
from .config import HardwareConfig, channels
from .errors import SafetyTrip, WatchdogExpired, card_error_text
from .homing import home, wait_still
from .safety import Supervisor
from .session import CardSession

# ---------------------------------------------------------------------------
# The plant
# ---------------------------------------------------------------------------


class HardwarePlant(CardSession):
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
        self._safety = Supervisor(cfg, self._T)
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
        wait_still(self)
        if yaw0 is not None and abs(self._yaw - yaw0) > self.config.homing_tolerance_deg * DEG:
            home(self, float(yaw0))
            wait_still(self)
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
            reason = self._safety.write(u, self._t)
            if reason is not None:
                self._trip(reason)
            self._write(u)
            if self._writes is not None:  # open loop: when, on the card's time, this voltage took effect
                self._writes.append((self.card_time + max(late, 0.0), u))
            for _ in range(self._n_sub):
                self._sample()
            self.periods += 1
            reason = self._safety.periods(self.periods, self.missed_deadlines) if self._closed_loop else None
            if reason is not None:
                self._trip(reason)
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
        voltage was in effect at each sample (:func:`~halfquad_gym.recording.voltage_in_effect`).  Closed-loop runs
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
        self._resume_collector()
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
        self._resume_collector()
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
        self._safety.new_episode()

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("the hardware plant is closed; make a new one")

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
        if self.monitor_channels:
            self.monitored.append((self._t, self._u, yaw, rate, *(float(x) for x in self._oth_buf[1:])))
        reason = self._safety.sample(self._t, self._u, yaw, rate)
        if reason is not None:
            self._trip(reason)

    def _trip(self, reason: str, kind: type[SafetyTrip] = SafetyTrip) -> None:
        failed = self._quiet_zero()
        self._tripped = reason
        self._resume_collector()
        where = self._safety.write_log(self.config.trip_log_path(time.time()))
        outputs = "Outputs set to 0 V and amplifiers off"
        if failed:
            outputs = f"The card refused the safe writes ({failed}); it holds its watchdog expiration states"
        raise kind(f"safety trip: {reason}. {outputs}{where}")
