"""The plant seam: what an environment steps, simulated or real.

An environment never touches the physics or the sensors directly; it steps a
:class:`Plant`, built for one control period ``dt``:

``reset(yaw0, rng)``
    Start an episode at rest at yaw ``yaw0`` (rad).  ``rng`` is the environment's
    generator; a simulated plant draws its randomised parameters, gyro bias and
    sensor noise from it.
``apply(voltage) -> applied``
    Hold ``voltage`` (V) for one period (zero-order hold) and return what was
    actually applied after saturation.
``measure() -> (encoder_yaw, gyro_rate)``
    What the sensors read now, rad and rad/s.
``truth() -> (yaw, yaw_rate) | None``
    The true state where the plant knows it (a simulator), ``None`` where it does not
    (hardware).  The environment's reward and ``info["yaw"]`` use the truth where there
    is one and the measurement otherwise.

:class:`SimulatedPlant` is :mod:`~halfquad_gym.dynamics` plus
:mod:`~halfquad_gym.sensors`.  The same class also runs a batch of ``num`` plants
(the vector environment), with per-row resets; each formula is written once for both
(:mod:`halfquad_gym.backend`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from . import dynamics, sensors
from .backend import Arrays, Floats
from .params import AeroParams, Profile, get_profile, validate_dt

__all__ = ["Plant", "SimulatedPlant", "SEQUENTIAL_ROWS"]

#: Resets of at most this many rows of a batch draw their plants episode by episode,
#: in the single plant's order of random draws; larger resets draw them row-parallel
#: (``Profile.sample_batch``), the same laws at a fraction of the cost.
SEQUENTIAL_ROWS = 64


@runtime_checkable
class Plant(Protocol):
    """One Aero behind a zero-order hold: simulated (:class:`SimulatedPlant`) or real."""

    #: control period, s
    dt: float

    @property
    def params(self) -> AeroParams:
        """The plant's parameters (this episode's, on a randomised simulator; the
        configured ones on hardware): voltage limit and sensor ranges."""
        ...

    def reset(self, yaw0: float, rng: np.random.Generator) -> None:
        """Start an episode at rest at ``yaw0``, rad."""
        ...

    def apply(self, voltage: float) -> float:
        """Hold ``voltage``, V, for one period; returns the applied (saturated) voltage."""
        ...

    def measure(self) -> tuple[float, float]:
        """Encoder yaw (rad) and gyro rate (rad/s), read now."""
        ...

    def truth(self) -> tuple[float, float] | None:
        """True yaw (rad) and yaw rate (rad/s), or None where unknown."""
        ...

    def close(self) -> None:
        """Release the plant (a device: outputs to 0 V, amplifiers off)."""
        ...


def _per_plant(values: Sequence[float]) -> Any:
    """One float where every plant shares a value (cheaper to broadcast), else an array."""
    arr = np.array(values, dtype=float)
    return float(arr[0]) if np.all(arr == arr[0]) else arr


class SimulatedPlant:
    """The simulated Aero: exact dynamics plus encoder and gyro models.

    Parameters
    ----------
    profile : str, Profile or AeroParams
        The plant; a randomised profile draws a new plant at every reset.
    dt : float
        Control period, s.
    num : int, optional
        ``None`` (default) for one plant on floats, which implements :class:`Plant`;
        an integer for a batch of ``num`` plants on arrays (the vector environment),
        whose methods take and return arrays and reset rows selectively.
    """

    def __init__(self, profile: str | Profile | AeroParams, dt: float, num: int | None = None) -> None:
        self.profile = Profile("custom", profile) if isinstance(profile, AeroParams) else get_profile(profile)
        if num is not None and (isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 1):
            raise ValueError(f"num must be None (one plant) or a positive integer, got {num!r}")
        self.num = None if num is None else int(num)
        self.xp = Floats if num is None else Arrays
        self.dt = validate_dt(dt)
        nominal = self.profile.nominal
        self._rng: np.random.Generator | None = None
        if self.num is None:
            self._set(nominal)
            self.state = dynamics.rest_state(0.0)
            self.bias: Any = 0.0
            self.meas: tuple[Any, Any] = (0.0, 0.0)
        else:
            n = self.num
            self._set([nominal] * n)
            self.state = dynamics.rest_state(np.zeros(n))
            self.bias = np.zeros(n)
            self.meas = (np.zeros(n), np.zeros(n))

    # -- parameters ----------------------------------------------------------
    def _set(self, params: AeroParams | list[AeroParams]) -> None:
        """Install plant parameters (one, or one per row) and their derived constants."""
        self.coef = dynamics.plant_coefficients(params, self.dt)
        plist = [params] if isinstance(params, AeroParams) else params
        self.plants = plist

        def const(fn: Any) -> Any:
            vals = [fn(p) for p in plist]
            return vals[0] if self.num is None else _per_plant(vals)

        self._q = const(lambda p: p.encoder_resolution)
        self._noise = const(lambda p: float(p.gyro_noise_std))
        self._range = const(lambda p: float(p.gyro_range))
        self.voltage_limit = const(lambda p: float(p.voltage_limit))

    @property
    def params(self) -> AeroParams:
        """This episode's parameters (of row 0 for a batch)."""
        return self.plants[0]

    # -- the Plant protocol ------------------------------------------------------
    def reset(
        self,
        yaw0: Any,
        rng: np.random.Generator,
        rows: np.ndarray | None = None,
        params: Sequence[AeroParams] | None = None,
    ) -> None:
        """Start episodes at rest at ``yaw0``.

        Parameters
        ----------
        yaw0 : float or ndarray
            Initial yaw, rad (one per reset row for a batch).
        rng : numpy.random.Generator
            Source of the randomised plant, the gyro bias and, until the next reset,
            the sensor noise.
        rows : ndarray of int, optional
            Batch only: the rows to reset (all by default).
        params : sequence of AeroParams, optional
            Batch only: one plant per reset row, instead of the profile's draw.
        """
        self._rng = rng
        if self.num is None:
            if rows is not None or params is not None:
                raise ValueError("rows and params are for a batch of plants (num=N)")
            if self.profile.randomized:
                self._set(self.profile.sample(rng))
            self.bias = sensors.draw_gyro_bias(self.params, rng)
            self.state = dynamics.rest_state(float(yaw0))
            return
        idx = np.arange(self.num) if rows is None else np.asarray(rows)
        if params is not None:
            if len(params) != idx.size or not all(isinstance(p, AeroParams) for p in params):
                raise ValueError(f"params must hold one AeroParams per reset row ({idx.size})")
            new = list(params)
        elif not self.profile.randomized:
            new = None
        elif idx.size <= SEQUENTIAL_ROWS:
            new = [self.profile.sample(rng) for _ in idx]
        else:
            new = self.profile.sample_batch(rng, idx.size)
        if new is not None:
            plants = list(self.plants)
            for i, p in zip(idx.tolist(), new, strict=True):
                plants[i] = p
            self._set(plants)
        bias = self.bias.copy()
        bias[idx] = sensors.draw_gyro_bias([self.plants[i] for i in idx], rng)
        self.bias = bias
        psi, w, v = (np.array(x, dtype=float, copy=True) for x in self.state)
        psi[idx], w[idx], v[idx] = yaw0, 0.0, 0.0
        self.state = dynamics.PlantState(psi, w, v)

    def apply(self, voltage: Any) -> Any:
        """Advance one period with ``voltage`` (V) held; returns the applied voltage."""
        self.state, u = dynamics.step(self.coef, self.state, voltage)
        return u

    def measure(self, rows: np.ndarray | None = None) -> tuple[Any, Any]:
        """Fresh sensor readings (all rows, or re-read only ``rows`` of a batch)."""
        if self._rng is None:
            raise RuntimeError("the plant has not been reset; call reset() first")
        psi, w = self.state.psi, self.state.omega
        if rows is None:
            self.meas = (
                sensors.encoder(psi, self._q, self.xp),
                sensors.gyro(w, self.bias, self._noise, self._range, self._rng, self.xp),
            )
            return self.meas

        def sub(x: Any) -> Any:
            return x[rows] if isinstance(x, np.ndarray) else x

        enc = sensors.encoder(psi[rows], sub(self._q), Arrays)
        gyr = sensors.gyro(w[rows], self.bias[rows], sub(self._noise), sub(self._range), self._rng, Arrays)
        e, g = self.meas[0].copy(), self.meas[1].copy()
        e[rows], g[rows] = enc, gyr
        self.meas = (e, g)
        return self.meas

    def truth(self) -> tuple[Any, Any]:
        """The true yaw (rad) and yaw rate (rad/s)."""
        return self.state.psi, self.state.omega

    def close(self) -> None:
        """Nothing to release on a simulator."""
