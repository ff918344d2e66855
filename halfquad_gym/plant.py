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

Two members are optional, and the environment asks for them by name:

* ``info() -> dict``: what the plant adds to each step's ``info`` (a simulator's
  ``disturbance_torque`` in an episode with a disturbance);
* ``takes_disturbance``: true where ``reset`` takes a ``disturbance=`` for one episode
  (``reset(options={"disturbance": ...})``).

:class:`SimulatedPlant` is :mod:`~halfquad_gym.dynamics` plus
:mod:`~halfquad_gym.sensors`.  The same class also runs a batch of ``num`` plants
(the vector environment), with per-row resets; each formula is written once for both
(:mod:`halfquad_gym.backend`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from . import dynamics, sensors
from .backend import Arrays, Floats
from .deprecation import renamed
from .disturbances import Disturbances, DisturbanceTrace, realize
from .params import AeroParams, Profile, get_profile, validate_dt
from .streams import Episodes, normal_at

__all__ = [
    "Plant",
    "SimulatedPlant",
    "simulator",
    "EpisodeDraw",
    "draw_episodes",
    "SensorConstants",
    "sensor_constants",
]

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


class EpisodeDraw(NamedTuple):
    """What episodes draw for their plants at reset (:func:`draw_episodes`), one entry per episode."""

    #: each episode's plant parameters: the profile's draw on a randomised profile, its nominal ones otherwise
    params: list[AeroParams]
    #: each episode's gyro bias, rad/s
    bias: np.ndarray
    #: each episode's key of its sensor-noise stream: sample ``k``'s noise is ``normal_at(key, k)``
    noise_keys: np.ndarray
    #: each episode's disturbance, sample by sample (``None`` where it has none)
    traces: list[DisturbanceTrace | None]


def draw_episodes(
    profile: Profile,
    episodes: Episodes,
    dt: float,
    horizon: int | None,
    disturbances: Sequence[Disturbances | None],
    params: Sequence[AeroParams] | None = None,
) -> EpisodeDraw:
    """The plant side of episodes ``episodes``, each from its own streams (:mod:`~halfquad_gym.streams`).

    This is the one episode draw of every simulator: :class:`SimulatedPlant` resets from
    it, one episode or a batch's rows alike, and so does the JAX environment's episode
    bank (:class:`~halfquad_gym.jax_env.EpisodeBank`).

    Parameters
    ----------
    profile : Profile
        The plants' profile; a randomised one draws each episode's plant.
    episodes : Episodes
        The episodes' streams.
    dt : float
        Control period, s.
    horizon : int or None
        Periods per episode (the length of a disturbance's realisation); needed where
        some episode has a disturbance.
    disturbances : sequence
        Each episode's disturbances (``None``: none).
    params : sequence of AeroParams, optional
        Each episode's plant parameters instead of the profile's.
    """
    n = len(episodes)
    if params is not None:
        drawn = list(params)
    elif profile.randomized:
        drawn = profile.sample_batch(episodes.draws("plant"), n)
    else:
        drawn = [profile.nominal] * n
    bias = sensors.gyro_bias(drawn, episodes.draws("bias").standard_normal())
    traces: list[DisturbanceTrace | None] = []
    for j, d in enumerate(disturbances):
        if d is None:
            traces.append(None)
        elif horizon is None:
            raise ValueError("a plant with a disturbance needs horizon= (the periods per episode)")
        else:
            traces.append(realize(d, episodes.generator(j, "disturbance"), dt, horizon))
    return EpisodeDraw(drawn, bias, episodes.key("noise"), traces)


class SensorConstants(NamedTuple):
    """What the sensors and the amplifier of a set of plants read with (:func:`sensor_constants`):
    a float shared by every plant, or one per plant."""

    #: the encoder's resolution, rad
    resolution: Any
    #: the gyro noise's standard deviation, rad/s
    noise_std: Any
    #: the gyro's range, rad/s
    full_scale: Any
    #: the encoder velocity's count difference spans this many periods (0: every plant reads its gyro) ...
    velocity_periods: int
    #: ... that is, this window, s (0 where a plant reads its gyro)
    window: Any
    #: the amplifier's voltage limit, V
    voltage_limit: Any


def sensor_constants(params: Sequence[AeroParams], dt: float, one: bool = False) -> SensorConstants:
    """The :class:`SensorConstants` of plants ``params`` at control period ``dt``: floats where ``one``
    (a single plant), else one float where every plant shares a value, and an array otherwise."""

    def const(fn: Any) -> Any:
        vals = [fn(p) for p in params]
        return vals[0] if one else _per_plant(vals)

    periods = sensors.velocity_periods([p.velocity_window for p in params], dt)
    return SensorConstants(
        const(lambda p: p.encoder_resolution),
        const(lambda p: float(p.gyro_noise_std)),
        const(lambda p: float(p.gyro_range)),
        periods,
        const(lambda p: periods * dt if p.velocity_window > 0.0 else 0.0),
        const(lambda p: float(p.voltage_limit)),
    )


def simulator(config: Any) -> Plant:
    """The simulated plant of an environment's configuration (an :class:`~halfquad_gym.task.EnvConfig`):
    its profile, its control period, and its disturbance over its episode's periods."""
    return SimulatedPlant(config.profile, config.dt, disturbance=config.disturbance, horizon=config.n_steps)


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
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1
        ):
            raise ValueError(f"horizon must be a positive number of periods, got {horizon!r}")
        self.disturbance = disturbance
        self.horizon = None if horizon is None else int(horizon)
        if disturbance is not None and horizon is None:
            raise ValueError("a plant with a disturbance needs horizon= (the periods per episode)")
        #: this episode's disturbance, sample by sample (one row per plant for a batch), or None
        self.trace: DisturbanceTrace | None = None
        #: the encoder's counts (rad) of the last ``velocity_periods`` periods and now, oldest first (a float or
        #: an array of rows each), or None where every row reads a gyro
        self._counts: tuple | None = None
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
        self.row_params = plist
        c = sensor_constants(plist, self.dt, one=self.num is None)
        self._q, self._noise, self._range = c.resolution, c.noise_std, c.full_scale
        self._periods_v, self._window, self.voltage_limit = c.velocity_periods, c.window, c.voltage_limit

    @property
    def params(self) -> AeroParams:
        """This episode's parameters (of row 0 for a batch)."""
        return self.row_params[0]

    @property
    def plants(self) -> list[AeroParams]:
        """:attr:`row_params`'s name in 0.4, for one release."""
        return renamed("SimulatedPlant.plants", "SimulatedPlant.row_params", self.row_params)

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
            d = self.disturbance if disturbance is DEFAULT else disturbance
            draw = draw_episodes(
                self.profile, eps, self.dt, self.horizon, [d], None if self.profile.randomized else self.row_params
            )
            if self.profile.randomized:
                self._set(draw.params[0])
            self.bias = float(draw.bias[0])
            self.state = dynamics.rest_state(float(yaw0))
            self._fill_counts(None)
            self.trace = draw.traces[0]
            self._key = int(draw.noise_keys[0])
            self._z = []  # this episode's noise, drawn for its whole horizon at the first reading
            self._k = 0
            return
        idx = np.arange(self.num) if rows is None else np.asarray(rows)
        eps = Episodes.coerce(seed, idx.size)
        if params is not None and (len(params) != idx.size or not all(isinstance(p, AeroParams) for p in params)):
            raise ValueError(f"params must hold one AeroParams per reset row ({idx.size})")
        if disturbance is DEFAULT:
            per_row = [self.disturbance] * idx.size
        elif isinstance(disturbance, list):
            if len(disturbance) != idx.size:
                raise ValueError(f"disturbance must be one for every reset row or a list of {idx.size}")
            per_row = disturbance
        else:
            per_row = [disturbance] * idx.size
        fixed = params is None and not self.profile.randomized  # the rows keep their plants
        draw = draw_episodes(
            self.profile,
            eps,
            self.dt,
            self.horizon,
            per_row,
            [self.row_params[i] for i in idx.tolist()] if fixed else params,
        )
        if not fixed:
            rows_now = list(self.row_params)
            for i, p in zip(idx.tolist(), draw.params, strict=True):
                rows_now[i] = p
            self._set(rows_now)
        bias = self.bias.copy()
        bias[idx] = draw.bias
        self.bias = bias
        psi, w, v = (np.array(x, dtype=float, copy=True) for x in self.state)
        psi[idx], w[idx], v[idx] = yaw0, 0.0, 0.0
        self.state = dynamics.PlantState(psi, w, v)
        self._fill_counts(idx)
        key = np.array(self._key, dtype=np.uint64) if np.ndim(self._key) else np.zeros(self.num, dtype=np.uint64)
        key[idx] = draw.noise_keys
        self._key = key
        k = np.array(self._k, dtype=np.int64) if np.ndim(self._k) else np.zeros(self.num, dtype=np.int64)
        k[idx] = 0
        self._k = k
        self._load_traces(idx, draw.traces)

    def _load_traces(self, idx: np.ndarray, traces: list[DisturbanceTrace | None]) -> None:
        """Install the disturbance traces of rows ``idx`` (a batch): zeros where a row has none."""
        if self.trace is None and all(t is None for t in traces):
            return
        assert self.horizon is not None  # draw_episodes needed it for any trace
        if self.trace is None:
            z = DisturbanceTrace.zeros(self.horizon)
            self.trace = DisturbanceTrace(*(np.tile(x, (self.num or 1, 1)) for x in z))
        for i, row in zip(idx.tolist(), traces, strict=True):
            for full, part in zip(self.trace, row or DisturbanceTrace.zeros(self.horizon), strict=True):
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
        if idx is None or self._counts is None or len(self._counts) != n:
            self._counts = (now,) * n
            return
        history = []
        for then in self._counts:
            then = then.copy()
            then[idx] = now[idx]
            history.append(then)
        self._counts = tuple(history)

    def _then(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        """:func:`sensors.read`'s encoder-velocity arguments (none where every row reads a gyro)."""
        if self._counts is None:
            return {}
        then, w = self._counts[0], self._window
        if rows is None:
            return {"counts_then": then, "window": w}
        return {"counts_then": then[rows], "window": w[rows] if isinstance(w, np.ndarray) else w}

    def _trace_now(self) -> DisturbanceTrace:
        """The disturbance trace at each row's current sample."""
        assert self.trace is not None
        if self.num is None:
            return self.trace.at(self._k)
        return self.trace.at(self._k, np.arange(self.num), Arrays)

    def apply(self, voltage: Any) -> Any:
        """Advance one period with ``voltage`` (V) held; returns the applied voltage."""
        if self.trace is None:
            self.state, u = dynamics.period(self.coef, self.state, voltage)
        else:
            now = self._trace_now()
            self.state, u = dynamics.period(self.coef, self.state, voltage, now.impulse, now.torque)
        self._k = self._k + 1
        if self._counts is not None:
            self._counts = sensors.shift_counts(self._counts, self._counts_now())
        return u

    #: ``reset`` takes ``disturbance=`` (the plant seam's optional member)
    takes_disturbance = True

    def info(self) -> dict[str, Any]:
        """What a step's ``info`` gets from the plant: the disturbance torque held over the last
        period (N m) in an episode with a disturbance, nothing otherwise."""
        return {} if self.trace is None else {"disturbance_torque": self.torque}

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
            faults = {} if tr is None else self._trace_now().faults(held=self.meas[0])
            self.meas = sensors.read(
                psi, w, self._q, self.bias, self._noise, self._range, self._normal(), self.xp, **faults, **self._then()
            )
            return self.meas

        def sub(x: Any) -> Any:
            return x[rows] if isinstance(x, np.ndarray) else x

        # rows just reset: the first sample of their traces (never dropped)
        first = {} if tr is None else tr.at(0, rows, Arrays).faults()
        enc, gyr = sensors.read(
            psi[rows],
            w[rows],
            sub(self._q),
            self.bias[rows],
            sub(self._noise),
            sub(self._range),
            self._normal(rows),
            Arrays,
            **first,
            **self._then(rows),
        )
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
