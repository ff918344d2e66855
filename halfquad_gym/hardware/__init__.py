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
:class:`SimulatedHIL` implements exactly the HIL calls this package uses, over the
project's simulator with any :class:`~halfquad_gym.params.AeroParams`, in real time or
on a virtual clock (``task_read`` returns at once and time advances one sample per
read).  It keeps the card's true record (every write, the watchdog's state and expiry,
the voltage the motors saw at every sample), so tests can check every exit path.

The package
-----------
One module per concern, every public name importable from ``halfquad_gym.hardware``:

* ``config``: :class:`HardwareConfig`, the Aero 2's channel map, the QLabs board;
* ``errors``: the SDK missing, the safety trips, a failed homing, :func:`card_error_text`;
* ``card``: opening a real card through Quanser's HIL API (imported only there);
* ``homing``: :class:`HomingServo`;
* ``plant``: :class:`HardwarePlant`;
* ``env``: :class:`HalfQuadYawHardwareEnv` (``HalfQuadYawHardware-v1``);
* ``simulated``: :class:`SimulatedHIL`, which nothing else in the package imports: the
  plant sees any card through its HIL API alone (a stand-in brings its own enumerations
  and, on a virtual clock, its clock).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .card import open_card
from .config import (
    ACCEL_CHANNELS,
    AERO2,
    AMPLIFIER_LIMIT,
    CARDS,
    CONFIG_FORMAT,
    GYRO_CHANNELS,
    HIL_INSTALL,
    LED_CHANNELS,
    OVERFLOW_MODES,
    QLABS_PORT,
    RATE_SOURCES,
    VELOCITY_CHANNELS,
    YAW_VELOCITY_CHANNEL,
    CardDescription,
    HardwareConfig,
    card_description,
    card_types,
    default_config_path,
    qlabs_board,
)
from .env import HalfQuadYawHardwareEnv
from .errors import CardUnavailable, HardwareUnavailable, HomingError, SafetyTrip, WatchdogExpired, card_error_text
from .homing import HomingServo
from .plant import HardwarePlant

if TYPE_CHECKING:  # the type checker sees them; at run time __getattr__ imports them on first use
    from .simulated import SimulatedHIL, SimulatedHILError

__all__ = [
    "HardwareConfig",
    "CardDescription",
    "CARDS",
    "AERO2",
    "card_description",
    "card_types",
    "HardwarePlant",
    "HalfQuadYawHardwareEnv",
    "SimulatedHIL",
    "SimulatedHILError",
    "HomingServo",
    "HardwareUnavailable",
    "CardUnavailable",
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
    "ACCEL_CHANNELS",
    "VELOCITY_CHANNELS",
    "AMPLIFIER_LIMIT",
    "RATE_SOURCES",
    "OVERFLOW_MODES",
    "CONFIG_FORMAT",
    "default_config_path",
]

#: the simulated card's names, imported from ``simulated`` on first use only
_SIMULATED = ("SimulatedHIL", "SimulatedHILError")


def __getattr__(name: str) -> Any:
    if name in _SIMULATED:
        from . import simulated

        return getattr(simulated, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
