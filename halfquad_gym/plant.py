"""The plant seam: what an environment steps, simulated or real.

An environment never touches the physics or the sensors directly; it steps a
:class:`Plant`, built for one control period ``dt``:

* ``reset(yaw0, seed)``: start an episode at rest at yaw ``yaw0`` (rad).  ``seed`` is the
  episode's seed (:mod:`~halfquad_gym.streams`); a simulated plant draws its randomised
  parameters, gyro bias, disturbances and sensor noise from the episode's streams.
* ``apply(voltage) -> applied``: hold ``voltage`` (V) for one period (zero-order hold) and
  return what was actually applied after saturation.
* ``measure() -> (encoder_yaw, rate)``: what the sensors read now, rad and rad/s (the rate
  from the gyro, or from the encoder's velocity on a plant with ``velocity_window > 0``).
* ``truth() -> (yaw, yaw_rate) | None``: the true state where the plant knows it (a
  simulator), ``None`` where it does not (hardware).  The environment's reward and
  ``info["yaw"]`` use the truth where there is one and the measurement otherwise.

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
from .disturbances import Disturbances, DisturbanceTrace, realize
from .params import AeroParams, Profile, get_profile, validate_dt
from .streams import Episodes, normal_at

__all__ = ["Plant", "SimulatedPlant"]

#: ``reset``'s default for ``disturbance``: the plant's own (as opposed to ``None``, none)
DEFAULT = object()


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

    def reset(self, yaw0: float, seed: Any) -> None:
        """Start an episode at rest at ``yaw0``, rad; ``seed`` is the episode's (:mod:`~halfquad_gym.streams`)."""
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
    disturbance : tuple, optional
        Disturbances of every episode (:func:`~halfquad_gym.disturbances.make_disturbances`);
        each reset draws their realisation for ``horizon`` periods.
    horizon : int, optional
        Periods per episode; needed with a disturbance.  Past it a disturbance stays
        at its last value.
    """

    def __init__(
        self,
        profile: str | Profile | AeroParams,
        dt: float,
        num: int | None = None,
        disturbance: Disturbances | None = None,
        horizon: int | None = None,
    ) -> None:
        self.profile = Profile("custom", profile) if isinstance(profile, AeroParams) else get_profile(profile)
        if num is not None and (isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 1):
            raise ValueError(f"num must be None (one plant) or a positive integer, got {num!r}")
        self.num = None if num is None else int(num)
        self.xp = Floats if num is None else Arrays
        self.dt = validate_dt(dt)
        nominal = self.profile.nominal
        self._key: Any = None  # each row's key of its episode's noise stream (None before a reset)
        self._z: list[float] = []  # one plant: its episode's standard-normal noise, sample by sample
        if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer))
                                    or horizon < 1):  # fmt: skip
            raise ValueError(f"horizon must be a positive number of periods, got {horizon!r}")
        self.disturbance = disturbance
        self.horizon = None if horizon is None else int(horizon)
        if disturbance is not None and horizon is None:
            raise ValueError("a plant with a disturbance needs horizon= (the periods per episode)")
        #: this episode's disturbance, sample by sample (one row per plant for a batch), or None
        self.trace: DisturbanceTrace | None = None
        #: the encoder's counts (rad) of the last ``velocity_window`` periods and now, oldest first (per row), or None
        self._counts: Any = None
        self._k: Any = 0  # the sample each row is at: of its noise stream and its disturbance trace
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
        #: the encoder velocity's count difference: over this many periods (0: every row reads a gyro) ...
        self._periods_v = sensors.velocity_periods([p.velocity_window for p in plist], self.dt)
        #: ... that is, over this window, s (0 where a row reads its gyro)
        self._window = const(lambda p: self._periods_v * self.dt if p.velocity_window > 0.0 else 0.0)
        self.voltage_limit = const(lambda p: float(p.voltage_limit))

    @property
    def params(self) -> AeroParams:
        """This episode's parameters (of row 0 for a batch)."""
        return self.plants[0]

    @property
    def sensor_constants(self) -> tuple[Any, Any, Any]:
        """Encoder resolution (rad), gyro noise standard deviation and gyro range (rad/s): a float
        shared by every plant, or one per plant."""
        return self._q, self._noise, self._range

    @property
    def velocity_periods(self) -> int:
        """The periods of the encoder velocity's count difference (0 where every row's rate is its gyro's)."""
        return self._periods_v

    @property
    def velocity_window(self) -> Any:
        """The encoder velocity's window, s (``velocity_periods * dt``; 0 where a row's rate is its gyro's):
        a float shared by every plant, or one per plant."""
        return self._window

    @property
    def noise_keys(self) -> Any:
        """Each row's key of its episode's noise stream (:func:`~halfquad_gym.streams.normal_at`; None
        before a reset): sample ``k``'s noise is ``normal_at(key, k)``."""
        return self._key

    # -- the Plant protocol ------------------------------------------------------
    def reset(
        self,
        yaw0: Any,
        seed: Any,
        rows: np.ndarray | None = None,
        params: Sequence[AeroParams] | None = None,
        disturbance: Any = DEFAULT,
    ) -> None:
        """Start episodes at rest at ``yaw0``.

        Parameters
        ----------
        yaw0 : float or ndarray
            Initial yaw, rad (one per reset row for a batch).
        seed : int, sequence of int, Episodes or numpy.random.Generator
            The episode's seed (one per reset row for a batch; :mod:`~halfquad_gym.streams`),
            or a generator to draw the seeds from.  The episode's randomised plant, gyro
            bias, disturbances and sensor noise come from its streams.
        rows : ndarray of int, optional
            Batch only: the rows to reset (all by default).
        params : sequence of AeroParams, optional
            Batch only: one plant per reset row, instead of the profile's draw.
        disturbance : tuple or None, optional
            This episode's disturbances instead of the plant's own (``None``: none); for a
            batch, one for every reset row or a list of one per reset row.
        """
        if self.num is None:
            if rows is not None or params is not None:
                raise ValueError("rows and params are for a batch of plants (num=N)")
            eps = Episodes.coerce(seed, 1)
            if self.profile.randomized:
                self._set(self.profile.sample_batch(eps.draws("plant"), 1)[0])
            self.bias = float(self._bias(eps, [self.params])[0])
            self.state = dynamics.rest_state(float(yaw0))
            self._fill_counts(None)
            d = self.disturbance if disturbance is DEFAULT else disturbance
            self.trace = None if d is None else realize(d, eps.generator(0, "disturbance"), self.dt, self._periods())
            self._key = int(eps.key("noise")[0])
            self._z = []  # this episode's noise, drawn for its whole horizon at the first reading
            self._k = 0
            return
        idx = np.arange(self.num) if rows is None else np.asarray(rows)
        eps = Episodes.coerce(seed, idx.size)
        if params is not None:
            if len(params) != idx.size or not all(isinstance(p, AeroParams) for p in params):
                raise ValueError(f"params must hold one AeroParams per reset row ({idx.size})")
            new = list(params)
        elif not self.profile.randomized:
            new = None
        else:
            new = self.profile.sample_batch(eps.draws("plant"), idx.size)
        if new is not None:
            plants = list(self.plants)
            for i, p in zip(idx.tolist(), new, strict=True):
                plants[i] = p
            self._set(plants)
        bias = self.bias.copy()
        bias[idx] = self._bias(eps, [self.plants[i] for i in idx])
        self.bias = bias
        psi, w, v = (np.array(x, dtype=float, copy=True) for x in self.state)
        psi[idx], w[idx], v[idx] = yaw0, 0.0, 0.0
        self.state = dynamics.PlantState(psi, w, v)
        self._fill_counts(idx)
        key = np.array(self._key, dtype=np.uint64) if np.ndim(self._key) else np.zeros(self.num, dtype=np.uint64)
        key[idx] = eps.key("noise")
        self._key = key
        k = np.array(self._k, dtype=np.int64) if np.ndim(self._k) else np.zeros(self.num, dtype=np.int64)
        k[idx] = 0
        self._k = k
        self._reset_traces(idx, eps, disturbance)

    @staticmethod
    def _bias(eps: Episodes, plants: Sequence[AeroParams]) -> np.ndarray:
        """Each reset row's gyro bias, rad/s, from its episode's bias stream."""
        return sensors.gyro_bias(plants, eps.draws("bias").standard_normal())

    def _periods(self) -> int:
        if self.horizon is None:
            raise ValueError("a plant with a disturbance needs horizon= (the periods per episode)")
        return self.horizon

    def _reset_traces(self, idx: np.ndarray, eps: Episodes, disturbance: Any) -> None:
        """Draw the disturbance traces of rows ``idx`` (a batch), each from its episode's stream."""
        n = self.num or 1
        if disturbance is DEFAULT:
            per_row = [self.disturbance] * idx.size
        elif isinstance(disturbance, list):
            if len(disturbance) != idx.size:
                raise ValueError(f"disturbance must be one for every reset row or a list of {idx.size}")
            per_row = disturbance
        else:
            per_row = [disturbance] * idx.size
        if self.trace is None and all(d is None for d in per_row):
            return
        steps = self._periods()
        if self.trace is None:
            z = DisturbanceTrace.zeros(steps)
            self.trace = DisturbanceTrace(*(np.tile(x, (n, 1)) for x in z))
        for j, (i, d) in enumerate(zip(idx.tolist(), per_row, strict=True)):
            row = DisturbanceTrace.zeros(steps) if d is None else realize(d, eps.generator(j, "disturbance"), self.dt,
                                                                          steps)  # fmt: skip
            for full, part in zip(self.trace, row, strict=True):
                full[i] = part

    def _counts_now(self) -> Any:
        """The encoder's counts of the true yaw now, rad (no read faults: what a card's velocity counts)."""
        return sensors.encoder(self.state.psi, self._q, self.xp)

    def _fill_counts(self, idx: np.ndarray | None) -> None:
        """The encoder velocity's history of the reset rows (``None``: the one plant): at rest, so their
        counts of the last periods are those of now."""
        if not self._periods_v:
            self._counts = None
            return
        now, n = self._counts_now(), self._periods_v + 1
        if idx is None:
            self._counts = [now] * n
            return
        if self._counts is None or np.shape(self._counts) != (self.num, n):
            self._counts = np.repeat(np.asarray(now, dtype=float)[:, None], n, axis=1)
        self._counts[idx] = np.asarray(now, dtype=float)[idx, None]

    def _push_counts(self) -> None:
        """After a period: the counts now join the encoder velocity's history, and the oldest leave it."""
        if self._counts is None:
            return
        now = self._counts_now()
        if self.num is None:
            self._counts = [*self._counts[1:], now]
        else:
            self._counts = np.concatenate([self._counts[:, 1:], np.asarray(now, dtype=float)[:, None]], axis=1)

    def _then(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        """:func:`sensors.read`'s encoder-velocity arguments (none where every row reads a gyro)."""
        if self._counts is None:
            return {}
        if self.num is None:
            return {"counts_then": self._counts[0], "window": self._window}
        w = self._window
        if rows is None:
            return {"counts_then": self._counts[:, 0], "window": w}
        return {"counts_then": self._counts[rows, 0], "window": w[rows] if isinstance(w, np.ndarray) else w}

    def _now(self, x: np.ndarray, lag: int = 0) -> Any:
        """Entry of a trace array at each row's current sample (``lag`` samples before; a float for one plant)."""
        if self.num is None:
            return x[min(self._k + lag, x.size - 1)].item()
        return x[np.arange(self.num), np.minimum(self._k + lag, x.shape[1] - 1)]

    def apply(self, voltage: Any) -> Any:
        """Advance one period with ``voltage`` (V) held; returns the applied voltage."""
        self._k = self._k + 1
        if self.trace is None:
            self.state, u = dynamics.step(self.coef, self.state, voltage)
        else:
            impulse = self._now(self.trace.impulse, -1)
            if self.xp.any(impulse != 0.0):
                self.state = dynamics.kick(self.coef, self.state, impulse)
            self.state, u = dynamics.step(self.coef, self.state, voltage, torque=self._now(self.trace.torque, -1))
        self._push_counts()
        return u

    @property
    def torque(self) -> Any:
        """The disturbance torque held over the last period, N m (0 without a disturbance)."""
        if self.trace is None:
            return 0.0 if self.num is None else np.zeros(self.num)
        if self.num is None:
            return self.trace.torque[max(self._k - 1, 0)].item()
        return self.trace.torque[np.arange(self.num), np.maximum(self._k - 1, 0)]

    def measure(self, rows: np.ndarray | None = None) -> tuple[Any, Any]:
        """Fresh sensor readings (all rows, or re-read only ``rows`` of a batch)."""
        if self._key is None:
            raise RuntimeError("the plant has not been reset; call reset() first")
        psi, w = self.state.psi, self.state.omega
        tr = self.trace
        if rows is None:
            faults = {} if tr is None else dict(offset=self._now(tr.encoder_offset), bias_step=self._now(tr.gyro_bias),
                                                drop=self._now(tr.encoder_drop), held=self.meas[0])  # fmt: skip
            self.meas = sensors.read(psi, w, self._q, self.bias, self._noise, self._range, self._normal(), self.xp,
                                     **faults, **self._then())  # fmt: skip
            return self.meas

        def sub(x: Any) -> Any:
            return x[rows] if isinstance(x, np.ndarray) else x

        # rows just reset: the first sample of their traces (never dropped)
        first = {} if tr is None else dict(offset=tr.encoder_offset[rows, 0], bias_step=tr.gyro_bias[rows, 0])
        enc, gyr = sensors.read(psi[rows], w[rows], sub(self._q), self.bias[rows], sub(self._noise), sub(self._range),
                                self._normal(rows), Arrays, **first, **self._then(rows))  # fmt: skip
        e, g = self.meas[0].copy(), self.meas[1].copy()
        e[rows], g[rows] = enc, gyr
        self.meas = (e, g)
        return self.meas

    def _normal(self, rows: np.ndarray | None = None) -> Any:
        """Each row's standard-normal noise of its current sample (0.0 where no gyro is noisy)."""
        if not self.xp.any(self._noise > 0.0):
            return 0.0
        if self.num is None:  # one plant: the episode's draws in one array call, then looked up
            if self._k >= len(self._z):  # (a card's plant may run many periods between two readings)
                n = max(self.horizon or 0, 1023, self._k - len(self._z)) + 1
                k = np.arange(len(self._z), len(self._z) + n, dtype=np.uint64)
                self._z += normal_at(np.full(n, self._key, dtype=np.uint64), k, Arrays).tolist()
            return self._z[self._k]
        key, k = (self._key, self._k) if rows is None else (self._key[rows], self._k[rows])
        return normal_at(key, k.astype(np.uint64), Arrays)

    def truth(self) -> tuple[Any, Any]:
        """The true yaw (rad) and yaw rate (rad/s)."""
        return self.state.psi, self.state.omega

    def close(self) -> None:
        """Nothing to release on a simulator."""
