"""The Aero's yaw sensors: a quadrature encoder and the IMU's gyro.

Both work on one plant (floats) or a batch (1-D arrays), with one formula each (see
:mod:`halfquad_gym.backend`), and draw randomness only from a passed
:class:`numpy.random.Generator`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .backend import Backend, backend_of
from .params import AeroParams

__all__ = ["encoder", "gyro", "draw_gyro_bias"]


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


def gyro(
    omega: Any, bias: Any, noise_std: Any, full_scale: Any, rng: np.random.Generator, xp: Backend | None = None
) -> Any:
    """Gyro reading of the yaw rate, rad/s: rate + bias + white noise, saturated.

    Parameters
    ----------
    omega : float or ndarray
        True yaw rate, rad/s.
    bias : float or ndarray
        Bias of this episode, rad/s (see :func:`draw_gyro_bias`).
    noise_std : float or ndarray
        White-noise standard deviation per sample, rad/s.  The noise is drawn only
        where some plant has a noisy gyro.
    full_scale : float or ndarray
        Range of the sensor, rad/s; readings saturate at +/- this value.
        (Arrays of one value per plant and floats shared by the batch can be mixed.)
    rng : numpy.random.Generator
        Source of the noise.
    xp : backend, optional
        Found from ``omega`` if omitted.

    Returns
    -------
    float or ndarray
    """
    xp = xp or backend_of(omega)
    r = omega + bias
    if xp.any(noise_std > 0.0):
        # one draw per plant: a float for one plant (shape None), an array for a batch
        r += rng.standard_normal(getattr(omega, "shape", None)) * noise_std
    return xp.clip(r, -full_scale, full_scale)


def draw_gyro_bias(params: AeroParams | Sequence[AeroParams], rng: np.random.Generator) -> Any:
    """A gyro bias, constant over an episode, rad/s: ``N(0, gyro_bias_std)`` per plant.

    One plant gives a float and draws only if its bias std is nonzero; a sequence of
    plants gives an array and draws one value per plant.
    """
    if isinstance(params, AeroParams):
        return float(rng.standard_normal() * params.gyro_bias_std) if params.gyro_bias_std > 0 else 0.0
    std = np.array([p.gyro_bias_std for p in params])
    return rng.standard_normal(len(std)) * std
