"""The recorder: a voltage program played on a plant, its sensors recorded as a :class:`~halfquad_gym.traces.Trace`.

One loop (:func:`play`) records every identification run: on the simulator
(:func:`simulate`, one plant, or :func:`simulate_batch`, many at once) and on any
:class:`~halfquad_gym.plant.Plant`, a real Aero included (:func:`record`).  Each
sample holds what the plant applied and what its sensors read, in float64.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from .params import AeroParams, Profile, get_profile
from .plant import SimulatedPlant
from .traces import Trace

__all__ = ["play", "simulate", "simulate_batch", "record", "voltage_in_effect"]


def play(plant: Any, voltage: np.ndarray, periods: int = 1, rows: int | None = None) -> tuple[np.ndarray, ...]:
    """Hold each value of ``voltage`` (V) for ``periods`` of the plant's periods, reading the sensors after each.

    ``plant`` is reset already.  ``rows`` is the size of a batch of plants (each gets the
    same program), ``None`` for one plant.

    Returns
    -------
    voltage, yaw, rate : ndarray
        ``len(voltage) + 1`` samples (one row per sample, a column per plant of a
        batch): the applied voltage over each value (the last repeats the one before),
        the encoder yaw and the rate at each sample, the first before the program.
    """
    n = len(voltage)
    shape = (n + 1,) if rows is None else (n + 1, rows)
    yaw, rate, volt = np.empty(shape), np.empty(shape), np.empty(shape)
    yaw[0], rate[0] = plant.measure()
    for k, u in enumerate(np.asarray(voltage, dtype=float)):
        v = float(u) if rows is None else np.full(rows, u)
        for _ in range(periods):
            volt[k] = plant.apply(v)
        yaw[k + 1], rate[k + 1] = plant.measure()
    volt[n] = volt[n - 1] if n else 0.0
    return volt, yaw, rate


def simulate(
    voltage: np.ndarray,
    profile: str | Profile = "lab",
    params: AeroParams | None = None,
    dt: float = 0.002,
    seed: int = 0,
) -> Trace:
    """Play a voltage program (one value per ``dt``) on the simulator, from rest at yaw 0, and record it.

    The plant is ``profile``'s, around ``params`` where given (as ``HalfQuadYaw-v1``'s
    ``profile`` and ``params``: a randomised profile draws the episode's plant); ``seed`` is
    the episode's (:mod:`~halfquad_gym.streams`), as ``HalfQuadYaw-v1`` reset with ``seed``
    draws it.
    """
    prof = get_profile(profile)
    plant = SimulatedPlant(prof if params is None else prof.with_nominal(params), dt)
    plant.reset(0.0, seed)
    volt, yaw, rate = play(plant, voltage)
    return Trace(np.arange(len(voltage) + 1) * dt, volt, yaw, rate)


def simulate_batch(
    voltage: np.ndarray,
    params: Sequence[AeroParams],
    dt: float = 0.002,
    seed: int = 0,
    start_yaw: np.ndarray | None = None,
) -> list[Trace]:
    """:func:`simulate` on ``len(params)`` plants at once (one batched plant), each with its own sensor noise,
    from rest at ``start_yaw`` (rad, one per plant; 0 by default)."""
    n = len(params)
    if n < 1:
        raise ValueError("simulate_batch needs at least one AeroParams")
    psi0 = np.zeros(n) if start_yaw is None else np.asarray(start_yaw, dtype=float)
    if psi0.shape != (n,):
        raise ValueError(f"start_yaw must hold one yaw per plant ({n}), got shape {psi0.shape}")
    plant = SimulatedPlant(params[0], dt, num=n)
    plant.reset(psi0, np.random.default_rng(seed), params=list(params))
    volt, yaw, rate = play(plant, voltage, rows=n)
    t = np.arange(len(voltage) + 1) * dt
    return [Trace(t, volt[:, i].copy(), yaw[:, i].copy(), rate[:, i].copy()) for i in range(n)]


def record(plant: Any, voltage: np.ndarray, dt: float) -> Trace:
    """Play a voltage program (one value per ``dt``) on any :class:`~halfquad_gym.plant.Plant` and record it.

    The recording of a real Aero (:class:`~halfquad_gym.hardware.HardwarePlant`) in the
    same format as :func:`simulate`.  The plant is first reset at rest where it is
    (no homing); each value is held for ``dt``, i.e. ``dt / plant.dt`` periods.  A device
    is parked afterwards (0 V, amplifiers off, watchdog stopped), so whatever the host
    does next (writing the CSV, fitting) cannot expire the watchdog mid-program.  On a
    device the program runs open loop (:meth:`HardwarePlant.open_loop`): a late host trips
    nothing, and the voltage column is what was in effect over each period (the write in
    effect at its middle, :func:`voltage_in_effect`), not what was meant, so the fits see
    what the Aero saw.

    Parameters
    ----------
    plant : Plant
        A reset-able plant; its period must divide ``dt``.
    voltage : ndarray
        The program, V.
    dt : float
        Its sample time, s.

    Returns
    -------
    Trace
        Yaw from the encoder, at ``dt``; ``yaw`` starts at 0.  The rate is the plant's
        gyro, except on a device whose rate is its card's encoder velocity
        (``rate_source="encoder_velocity"``, as Quanser's Aero 2 driver reads it): that
        channel counts backwards over a window and lags by half of it, so the trace
        keeps no rate column and the fits take the rate from the encoder's counts with
        no delay (:meth:`Trace.rate`); its readings are kept as ``velocity``, for
        :func:`~halfquad_gym.identify.velocity_window`.
    """
    reps = dt / plant.dt
    if abs(reps - round(reps)) > 1e-6 or round(reps) < 1:
        raise ValueError(f"the program's dt={dt!r} s must be a whole number of the plant's periods ({plant.dt!r} s)")
    device = hasattr(plant, "park")
    # a device starts where it comes to rest (no homing: its last reading may predate a park it coasted through)
    plant.reset(None if device else plant.measure()[0], np.random.default_rng(0))
    n = len(voltage)
    loop = plant.open_loop() if device else contextlib.nullcontext(None)
    with loop as writes:
        t0 = plant.card_time if device else 0.0
        volt, yaw, rate = play(plant, voltage, int(round(reps)))
        if device:  # at once: 0 V, amplifiers off, watchdog stopped until the next reset, before any other work
            plant.park()
    if writes is not None:  # what was in effect over each period, however late the host wrote it
        volt[:n] = voltage_in_effect(writes, t0 + (np.arange(n) + 0.5) * dt)
        volt[n] = volt[n - 1] if n else 0.0
    from_counts = device and getattr(plant.config, "rate_source", None) == "encoder_velocity"
    if from_counts:  # the fits take the rate from the counts; the channel's readings tell its window
        return Trace(np.arange(n + 1) * dt, volt, yaw - yaw[0], None, velocity=rate)
    return Trace(np.arange(n + 1) * dt, volt, yaw - yaw[0], rate)


def voltage_in_effect(writes: Sequence[tuple[float, float]], times: np.ndarray) -> np.ndarray:
    """The voltage in effect at each of ``times``: the last write at or before it, 0 V before the first.

    Parameters
    ----------
    writes : sequence of (float, float)
        ``(time, V)`` of every write, in order (:meth:`HardwarePlant.open_loop`'s log).
    times : ndarray
        The instants, on the same clock.
    """
    if not writes:
        return np.zeros(len(times))
    w = np.asarray(writes, dtype=float)
    i = np.searchsorted(w[:, 0], np.asarray(times, dtype=float), side="right") - 1
    return np.where(i >= 0, w[np.maximum(i, 0), 1], 0.0)
