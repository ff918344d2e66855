"""The Aero's yaw sensors: a quadrature encoder, the IMU's gyro, and the card's encoder velocity.

The yaw rate is read by the gyro, or, on a plant with ``velocity_window > 0``
(:class:`~halfquad_gym.params.AeroParams`), by the encoder's velocity: the counts gained
over that window, per second, as a card's velocity channel gives it (Quanser's Aero 2
driver reads the yaw rate there, other input 14003).

Both work on one plant (floats) or a batch (1-D arrays), with one formula each (see
:mod:`halfquad_gym.backend`).  They draw nothing themselves: the noise comes in as
standard-normal draws of the episode's streams (:mod:`halfquad_gym.streams`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .backend import Backend, backend_of
from .params import AeroParams

__all__ = ["encoder", "gyro", "encoder_velocity", "velocity_periods", "gyro_bias", "read", "shift_counts"]


def encoder(psi: Any, resolution: Any, xp: Backend | None = None) -> Any:
    """Encoder reading of the yaw, rad: ``psi`` rounded to the nearest count.

    Parameters
    ----------
    psi : float or ndarray
        True yaw, rad.
    resolution : float or ndarray
        Encoder quantum ``2 pi / counts``, rad; 0 for an ideal sensor.
    xp : backend, optional
        :class:`~halfquad_gym.backend.Floats` or ``Arrays``; found from the inputs if omitted.

    Returns
    -------
    float or ndarray
        Measured yaw, rad, within ``resolution / 2`` of ``psi``.
    """
    xp = xp or backend_of(psi, resolution)
    on = resolution > 0.0
    every = xp.all(on)
    q = resolution if every else xp.where(on, resolution, 1.0)
    counts = xp.rint(psi / q) * q
    return counts if every else xp.where(on, counts, psi)


def gyro(omega: Any, bias: Any, noise_std: Any, full_scale: Any, normal: Any, xp: Backend | None = None) -> Any:
    """Gyro reading of the yaw rate, rad/s: rate + bias + white noise, saturated.

    Parameters
    ----------
    omega : float or ndarray
        True yaw rate, rad/s.
    bias : float or ndarray
        Bias of this episode, rad/s (see :func:`gyro_bias`).
    noise_std : float or ndarray
        White-noise standard deviation per sample, rad/s.
    full_scale : float or ndarray
        Range of the sensor, rad/s; readings saturate at +/- this value.
        (Arrays of one value per plant and floats shared by the batch can be mixed.)
    normal : float or ndarray
        This sample's standard-normal draw (one per plant; :func:`~halfquad_gym.streams.normal_at`).
    xp : backend, optional
        Found from ``omega`` if omitted.

    Returns
    -------
    float or ndarray
    """
    xp = xp or backend_of(omega)
    return xp.clip(omega + bias + normal * noise_std, -full_scale, full_scale)


def encoder_velocity(counts: Any, counts_then: Any, seconds: Any, full_scale: Any, xp: Backend | None = None) -> Any:
    """The encoder's velocity, rad/s: the counts gained over the last ``seconds``, per second.

    A card's velocity channel computes it so: it is quantised to ``resolution / seconds``, reads 0
    at rest and lags the true rate by half its window.  It saturates at ``full_scale`` as the
    gyro's reading does, so that the observation keeps its bounds.

    Parameters
    ----------
    counts, counts_then : float or ndarray
        The encoder's yaw now and ``seconds`` ago (:func:`encoder`, without read faults), rad.
    seconds : float or ndarray
        The window, s, > 0.
    full_scale : float or ndarray
        Range of the reading, rad/s.
    xp : backend, optional
        Found from ``counts`` if omitted.
    """
    xp = xp or backend_of(counts)
    return xp.clip((counts - counts_then) / seconds, -full_scale, full_scale)


def velocity_periods(window: Sequence[float], dt: float) -> int:
    """The control periods over which a simulated plant counts its encoder's velocity: ``window / dt``
    rounded, at least 1 (0 where every plant reads a gyro).

    A batch counts over one number of periods: plants with two different nonzero windows
    raise ``ValueError``.
    """
    windows = sorted({float(w) for w in window if w > 0.0})
    if len(windows) > 1:
        raise ValueError(
            f"the plants' velocity_window differ ({windows} s); a batch reads one encoder velocity "
            "window (or the gyro, 0)"
        )
    return max(1, round(windows[0] / dt)) if windows else 0


def shift_counts(counts: tuple, now: Any) -> tuple:
    """The encoder velocity's history of counts (oldest first) after a period: the counts
    ``now`` join it, and the oldest leave."""
    return (*counts[1:], now)


def gyro_bias(params: Sequence[AeroParams], normal: np.ndarray) -> np.ndarray:
    """Gyro biases, constant over an episode, rad/s: ``N(0, gyro_bias_std)`` per plant, from one
    standard-normal draw per plant."""
    return np.asarray(normal, dtype=float) * np.array([p.gyro_bias_std for p in params])


def read(
    psi: Any,
    omega: Any,
    resolution: Any,
    bias: Any,
    noise_std: Any,
    full_scale: Any,
    normal: Any,
    xp: Backend,
    offset: Any = None,
    bias_step: Any = None,
    drop: Any = None,
    held: Any = None,
    counts_then: Any = None,
    window: Any = None,
) -> tuple[Any, Any]:
    """Both sensors' readings, with the sensor faults of a disturbance where there are any.

    ``offset`` (rad) is added to the encoder's reading and ``bias_step`` (rad/s) to the
    gyro's bias; where ``drop`` is true the encoder holds its last reading ``held``.
    Given ``counts_then`` (the encoder's counts ``window`` s ago, rad), the rate is the
    encoder's velocity (:func:`encoder_velocity`) where ``window > 0``, and the gyro's
    where it is 0.  The other arguments are those of :func:`encoder` and :func:`gyro`.

    Returns
    -------
    encoder_yaw, rate : float or array
    """
    counts = enc = encoder(psi, resolution, xp)
    if offset is not None:
        enc = enc + offset
    if bias_step is not None:
        bias = bias + bias_step
    if drop is not None:
        enc = xp.where(drop, held, enc)
    rate = gyro(omega, bias, noise_std, full_scale, normal, xp)
    if counts_then is not None:
        on = window > 0.0
        rate = xp.where(on, encoder_velocity(counts, counts_then, xp.where(on, window, 1.0), full_scale, xp), rate)
    return enc, rate
