"""The Aero's yaw sensors: a quadrature encoder and the IMU's gyro.

Both work on one plant (floats) or a batch (1-D arrays) and draw randomness only
from a passed :class:`numpy.random.Generator`.
"""

from __future__ import annotations

import numpy as np

from .params import AeroParams

__all__ = ["encoder", "gyro", "draw_gyro_bias"]


def encoder(psi, resolution):
    """Encoder reading of the yaw, rad: ``psi`` rounded to the nearest count.

    Parameters
    ----------
    psi : float or ndarray
        True yaw, rad.
    resolution : float or ndarray
        Encoder quantum ``2 pi / counts``, rad; 0 for an ideal sensor.

    Returns
    -------
    float or ndarray
        Measured yaw, rad, within ``resolution / 2`` of ``psi``.
    """
    if isinstance(resolution, np.ndarray):
        q = resolution
        if q.min() > 0.0:
            return np.rint(psi / q) * q
        safe = np.where(q > 0.0, q, 1.0)
        return np.where(q > 0.0, np.rint(psi / safe) * safe, psi)
    if resolution <= 0.0:
        return psi
    if isinstance(psi, np.ndarray):
        return np.rint(psi / resolution) * resolution
    return round(psi / resolution) * resolution  # half to even, like np.rint


def gyro(omega, bias, noise_std, full_scale, rng: np.random.Generator):
    """Gyro reading of the yaw rate, rad/s: rate + bias + white noise, saturated.

    Parameters
    ----------
    omega : float or ndarray
        True yaw rate, rad/s.
    bias : float or ndarray
        Bias of this episode, rad/s (see :func:`draw_gyro_bias`).
    noise_std : float or ndarray
        White-noise standard deviation per sample, rad/s.
    full_scale : float or ndarray
        Range of the sensor, rad/s; readings saturate at +/- this value.
    (Arrays of one value per plant and floats shared by the batch can be mixed.)
    rng : numpy.random.Generator
        Source of the noise.

    Returns
    -------
    float or ndarray
    """
    if isinstance(omega, np.ndarray):
        r = rng.standard_normal(omega.shape)
        r *= noise_std
        r += omega
        r += bias
        return np.minimum(np.maximum(r, -full_scale, out=r), full_scale, out=r)
    r = omega + bias + (rng.standard_normal() * noise_std if noise_std > 0.0 else 0.0)
    return full_scale if r > full_scale else (-full_scale if r < -full_scale else r)


def draw_gyro_bias(params: AeroParams | list[AeroParams], rng: np.random.Generator):
    """A gyro bias, constant over an episode, rad/s: ``N(0, gyro_bias_std)`` per plant."""
    if isinstance(params, AeroParams):
        return float(rng.standard_normal() * params.gyro_bias_std) if params.gyro_bias_std > 0 else 0.0
    std = np.array([p.gyro_bias_std for p in params])
    return rng.standard_normal(len(std)) * std
