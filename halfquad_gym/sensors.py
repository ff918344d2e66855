"""The Aero's yaw sensors: a quadrature encoder and the IMU's gyro.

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

__all__ = ["encoder", "gyro", "gyro_bias", "read"]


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
) -> tuple[Any, Any]:
    """Both sensors' readings, with the sensor faults of a disturbance where there are any.

    ``offset`` (rad) is added to the encoder's reading and ``bias_step`` (rad/s) to the
    gyro's bias; where ``drop`` is true the encoder holds its last reading ``held``.
    The other arguments are those of :func:`encoder` and :func:`gyro`.

    Returns
    -------
    encoder_yaw, gyro_rate : float or array
    """
    enc = encoder(psi, resolution, xp)
    if offset is not None:
        enc = enc + offset
    if bias_step is not None:
        bias = bias + bias_step
    if drop is not None:
        enc = xp.where(drop, held, enc)
    return enc, gyro(omega, bias, noise_std, full_scale, normal, xp)
