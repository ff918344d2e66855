"""The card session of a :class:`~halfquad_gym.hardware.HardwarePlant`: Quanser's conventions for a card.

Configuring the channels and the optional settings a card may refuse, arming the
watchdog (with its expiration states: 0 V, amplifiers off, LED) and the reader task,
writing the motors, Quanser's stop sequence, and SIGTERM turned into an exit that runs
it.  :class:`HardwarePlant` is a :class:`CardSession` that adds the plant's period, the
safety supervisor and the homing.
"""

from __future__ import annotations

import gc
import math
import signal
import threading
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from .card import HILConstants
from .config import AMPLIFIER_LIMIT, LED_EXPIRED, LED_RUNNING, LED_STOPPED, HardwareConfig
from .errors import card_error_text, is_not_supported

__all__ = ["CardSession", "Collector"]


class Collector:
    """Python's cyclic garbage collector, paused while any card of the process is armed.

    A full collection walks every object the process holds (tens of milliseconds with
    torch or JAX loaded, and more as a recording's samples pile up), and it comes when
    the allocations say so: in the middle of an episode, a period that waits for it is
    late, and a long one expires the watchdog.  So arming a card collects once, while
    nothing waits (the watchdog not yet started), freezes what survives (``gc.freeze``:
    no later collection walks it) and disables the collector; parking, closing or a trip
    turns it back on.  Reference counting still frees everything that is not a cycle.
    """

    held = 0
    was_enabled = True

    @classmethod
    def pause(cls) -> None:
        if cls.held == 0:
            cls.was_enabled = gc.isenabled()
            gc.collect()
            gc.freeze()
            gc.disable()
        cls.held += 1

    @classmethod
    def resume(cls) -> None:
        if cls.held == 0:
            return
        cls.held -= 1
        if cls.held == 0:
            gc.unfreeze()
            if cls.was_enabled:
                gc.enable()


class CardSession:
    """The card's side of a plant: configured, armed, written and stopped as Quanser's examples do.

    A subclass sets the attributes these methods read (``config``, ``_card``, the channels
    ``_ao``, ``_do``, ``_led``, ``_enc``, ``_oth``, ``_k``) before it arms.
    """

    config: HardwareConfig
    _card: Any
    _k: HILConstants
    _ao: np.ndarray
    _do: np.ndarray
    _led: np.ndarray | None
    _enc: np.ndarray
    _oth: np.ndarray
    _signs: np.ndarray
    _task: Any
    _safety: Any
    _prev_sigterm: Any
    _armed: bool
    _tripped: str | None
    _u: float
    _m: int
    _t0: float
    unsupported: list[str]
    #: this plant holds the collector paused (:class:`Collector`)
    _holds_collector = False

    def _pause_collector(self) -> None:
        if not self._holds_collector:
            Collector.pause()
            self._holds_collector = True

    def _resume_collector(self) -> None:
        if self._holds_collector:
            self._holds_collector = False
            Collector.resume()

    def _sample(self) -> None:
        """Read one sample (the plant's)."""
        raise NotImplementedError

    def _expired_trip(self, exc: BaseException | None = None) -> None:
        """Trip on an expired watchdog (the plant's)."""
        raise NotImplementedError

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
        self._optional(
            "set_encoder_quadrature_mode",
            lambda: card.set_encoder_quadrature_mode(self._enc, 1, np.full(1, k.quadrature_4x, dtype=np.int32)),
        )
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
            warnings.warn(
                f"the card does not support {name} ({card_error_text(exc)}); going on with the card's default",
                RuntimeWarning,
                stacklevel=3,
            )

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
        self._pause_collector()  # before the watchdog starts: the one collection waits for nothing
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
        self._task = card.task_create_reader(
            int(c.sample_rate), None, 0, self._enc, 1, None, 0, self._oth, int(self._oth.size)
        )
        card.task_set_buffer_overflow_mode(self._task, k.overflow[c.resolved_buffer_overflow])
        card.task_start(self._task, k.clock0, c.sample_rate, k.infinite)
        self._tripped = None
        self._armed = True
        self._m = -1
        self._t0 = math.inf
        self._safety.rearmed()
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
