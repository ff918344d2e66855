"""``HalfQuadYaw-v1`` on JAX: the task's functional core under ``jit`` and ``vmap``.

The same formulas as the numpy environments (:mod:`~halfquad_gym.dynamics`,
:mod:`~halfquad_gym.sensors`, :mod:`~halfquad_gym.streams` and the task's core,
:mod:`~halfquad_gym.core`) run here on the ``jax.numpy`` backend
(:mod:`~halfquad_gym.backend_jax`), in float64.  Nothing is rewritten for JAX.

What an episode draws (its plant on a randomised profile, its gyro bias, its
reference schedule, its disturbances and its sensor noise) is drawn once, by numpy,
into an :class:`EpisodeBank`: exactly the episodes that
:class:`~halfquad_gym.vector.HalfQuadYawVectorEnv` runs for the same seeds.  A reset
under ``jit`` then picks an episode of the bank, and a step is pure arithmetic on the
state.  So, for the same episodes and actions, the JAX batch and the numpy vector env
agree to a few ulp (``tests/test_jax_env.py``).

* :class:`JaxYaw`: the pure functions (``initial``, ``step``, ``observation``) over an
  explicit :class:`JaxState`, for one env (0-d arrays, e.g. under ``vmap``) or a batch
  (1-D arrays) alike.
* :class:`HalfQuadYawFuncEnv`: the same as a Gymnasium ``FuncEnv``, for
  ``gymnasium.envs.functional_jax_env.FunctionalJaxEnv`` and ``FunctionalJaxVectorEnv``.
* :func:`gymnax_env`: the same with gymnax's ``Environment`` interface, which JAX RL
  libraries (rejax, PureJaxRL) train on.

Requires the ``jax`` extra (``pip install "halfquad_gym[jax]"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple, Unpack

import numpy as np
from gymnasium import spaces
from gymnasium.experimental.functional import FuncEnv

from . import core, dynamics, sensors
from .backend_jax import Jax, jax, jnp
from .disturbances import DisturbanceTrace
from .extras import renderer_imports_deferred
from .plant import draw_episodes, sensor_constants
from .references import draw_schedules
from .streams import Episodes, normal_at
from .task import OBS_NAMES, EnvConfig, EnvKwargs, RewardWeights
from .task import observation_space as task_observation_space

__all__ = ["EpisodeBank", "JaxState", "JaxYaw", "HalfQuadYawFuncEnv", "gymnax_env"]


class BankArrays(NamedTuple):
    """The arrays of an :class:`EpisodeBank` (a pytree: the ``params`` of the functional env).

    One row per episode; ``reference`` and ``segment`` have ``n_steps + 1`` columns
    (the setpoint and its level index at each sample), the disturbance traces too.
    """

    coefficients: dict  # name -> (E,) array, empty where every episode has the same plant
    resolution: Any
    noise_std: Any
    full_scale: Any
    bias: Any
    noise: Any  # (E, n_steps + 1): the standard-normal gyro noise of each sample (streams.normal_at)
    yaw0: Any
    reference: Any
    segment: Any
    trace: tuple  # DisturbanceTrace's five (E, n_steps + 1) arrays, or () without disturbances
    window: Any  # (E,): the encoder velocity's window, s (0 where the rate is the gyro's)


@dataclass(frozen=True)
class EpisodeBank:
    """Episodes drawn by numpy for the JAX environment: what each one draws at its reset.

    Build with :meth:`draw`.

    Attributes
    ----------
    seeds : ndarray of int
        The episodes' seeds (:mod:`~halfquad_gym.streams`).
    dt : float
        Control period, s.
    n_steps : int
        Periods per episode.
    coefficients : Coefficients
        The episodes' plants (:func:`~halfquad_gym.dynamics.plant_coefficients`: one
        float form where every episode has the same plant).
    weights : RewardWeights
        The reward's weights.
    arrays : BankArrays
        Everything else, one row per episode, as numpy arrays.
    observation_high : ndarray
        The observation space's upper bounds (those of the profile's nominal sensors).
    velocity_periods : int
        The periods of the encoder velocity's count difference (0: every episode's rate is the gyro's).
    """

    seeds: np.ndarray
    dt: float
    n_steps: int
    coefficients: dynamics.Coefficients
    weights: RewardWeights
    arrays: BankArrays
    observation_high: np.ndarray
    velocity_periods: int = 0

    @classmethod
    def draw(cls, seeds: Sequence[int], **kwargs: Unpack[EnvKwargs]) -> EpisodeBank:
        """The episodes of ``seeds`` (non-negative ints), as ``HalfQuadYaw-v1`` with ``kwargs`` runs them.

        Each episode is drawn from its seed's streams by the simulators' one episode draw
        (:func:`~halfquad_gym.plant.draw_episodes`) and the one setpoint sampler
        (:meth:`~halfquad_gym.references.ScheduleBatch.sample`): the JAX env runs the same
        episodes as single envs reset with each seed, and as a
        :class:`~halfquad_gym.vector.HalfQuadYawVectorEnv` reset with ``seed=list(seeds)``.
        """
        given = [int(s) for s in seeds]
        if not given:
            raise ValueError("an episode bank needs at least one seed")
        cfg = EnvConfig.make(**kwargs)
        episodes = Episodes.of(given)
        n, steps = len(given), cfg.n_steps
        draw = draw_episodes(cfg.profile, episodes, cfg.dt, steps, [cfg.disturbance] * n)
        coef = dynamics.plant_coefficients(draw.params, cfg.dt)
        cols = {} if coef.uniform else {k: np.asarray(v) for k, v in coef.columns().items()}
        sc = sensor_constants(draw.params, cfg.dt)
        schedules = draw_schedules(cfg.schedule, episodes, cfg.episode_seconds)
        reference, segment = schedules.sample(cfg.dt, steps)

        def per_row(x: Any) -> np.ndarray:
            return np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()

        traces = draw.traces
        arrays = BankArrays(
            coefficients=cols,
            resolution=per_row(sc.resolution),
            noise_std=per_row(sc.noise_std),
            full_scale=per_row(sc.full_scale),
            bias=per_row(draw.bias),
            # each episode's noise, sample by sample, drawn as the numpy plants draw it
            noise=normal_at(
                np.repeat(np.asarray(draw.noise_keys, dtype=np.uint64)[:, None], steps + 1, axis=1),
                np.broadcast_to(np.arange(steps + 1, dtype=np.uint64), (n, steps + 1)),
            ),
            yaw0=per_row(schedules.initial_yaw),
            reference=reference,
            segment=segment.astype(np.int32),
            trace=()
            if all(t is None for t in traces)
            else tuple(np.stack([(t or DisturbanceTrace.zeros(steps))[j] for t in traces]) for j in range(5)),
            window=per_row(sc.window),
        )
        high = np.asarray(task_observation_space(cfg.profile.nominal).high, dtype=np.float64)
        return cls(
            np.asarray(given, dtype=np.uint64),
            cfg.dt,
            steps,
            coef,
            cfg.reward_weights,
            arrays,
            high,
            sc.velocity_periods,
        )

    def __len__(self) -> int:
        return len(self.seeds)


class JaxState(NamedTuple):
    """The state of one env (0-d arrays) or of a batch (1-D arrays): a pytree.

    Attributes
    ----------
    episode : int array
        The bank row this env runs.
    k : int array
        Periods since the reset.
    plant : PlantState
        The true yaw, rate and lagged thrust voltage.
    encoder, gyro : float arrays
        The sensors' last readings, rad and rad/s.
    track : Track
        The task's bookkeeping (:mod:`~halfquad_gym.core`).
    voltage : float array
        The voltage applied over the last period, V.
    reward : float array
        The last period's reward (0 at reset).
    counts : tuple of float arrays
        The encoder's counts (rad, no read faults) of the last ``bank.velocity_periods`` samples,
        oldest first and now last, for the encoder velocity; ``()`` where every rate is a gyro's.
    """

    episode: Any
    k: Any
    plant: dynamics.PlantState
    encoder: Any
    gyro: Any
    track: core.Track
    voltage: Any
    reward: Any
    counts: tuple = ()


class JaxYaw:
    """``HalfQuadYaw-v1`` as pure functions over a :class:`JaxState`, on an :class:`EpisodeBank`.

    Every method works for one env (scalars) and for a batch (arrays of one shape),
    under ``jax.jit`` and ``jax.vmap``; ``params`` is the bank's arrays in ``jax.numpy``
    (:attr:`params`).
    """

    def __init__(self, bank: EpisodeBank) -> None:
        self.bank = bank
        self.dt = bank.dt
        self.n_steps = bank.n_steps
        self.num_episodes = len(bank)
        self.weights = bank.weights
        self._coef = replace(bank.coefficients, xp=Jax)
        self.params: BankArrays = jax.tree_util.tree_map(jnp.asarray, bank.arrays)
        self.observation_high = bank.observation_high

    # -- the plant of each row -------------------------------------------------------
    def coefficients(self, params: BankArrays, episode: Any) -> dynamics.Coefficients:
        """The plant coefficients of each row's episode (shared floats where every episode has the same plant)."""
        if not params.coefficients:
            return self._coef
        return self._coef.with_columns({k: v[episode] for k, v in params.coefficients.items()}, Jax)

    def _read(
        self, params: BankArrays, episode: Any, k: Any, plant: dynamics.PlantState, held: Any, counts_then: Any = None
    ) -> tuple:
        """The sensors' readings at sample ``k`` of each row's episode; an encoder drop holds ``held``
        (``None``: a reset's reading, never dropped), and the encoder velocity counts from ``counts_then``."""
        faults: dict = {}
        if params.trace:
            faults = DisturbanceTrace(*params.trace).at(k, episode, Jax).faults(held)
        if counts_then is not None:
            faults.update(counts_then=counts_then, window=params.window[episode])
        normal = params.noise[episode, k]
        return sensors.read(
            plant.psi,
            plant.omega,
            params.resolution[episode],
            params.bias[episode],
            params.noise_std[episode],
            params.full_scale[episode],
            normal,
            Jax,
            **faults,
        )

    # -- the functional env ------------------------------------------------------------
    def initial(self, params: BankArrays, episode: Any) -> JaxState:
        """Each row at the start of its episode ``episode`` (a bank row, int array)."""
        episode = jnp.asarray(episode, dtype=jnp.int32)
        yaw0 = params.yaw0[episode]
        zero = jnp.zeros(jnp.shape(yaw0))
        plant = dynamics.PlantState(yaw0, zero, zero)
        k = jnp.zeros(jnp.shape(episode), dtype=jnp.int32)
        # at rest: the counts of the last periods are those of now (the encoder velocity reads 0)
        counts = (sensors.encoder(yaw0, params.resolution[episode], Jax),) * self.bank.velocity_periods
        enc, gyr = self._read(params, episode, k, plant, None, counts[0] if counts else None)
        track = core.begin(params.reference[episode, 0], yaw0, Jax)
        return JaxState(episode, k, plant, enc, gyr, track, zero, zero, counts)

    def step(self, params: BankArrays, state: JaxState, action: Any) -> tuple[JaxState, Any]:
        """The state after one period with ``action`` (in [-1, 1]; clipped), and whether the episode is over."""
        ep, k = state.episode, state.k
        coef = self.coefficients(params, ep)
        k1 = k + 1

        def hold(voltage: Any) -> core.Reading:
            if params.trace:
                now = DisturbanceTrace(*params.trace).at(k, ep, Jax)
                plant, u = dynamics.period(coef, state.plant, voltage, now.impulse, now.torque)
            else:
                plant, u = dynamics.period(coef, state.plant, voltage)
            counts = state.counts
            if counts:  # the counts now join the encoder velocity's history; the oldest is its start
                then = counts[0]
                counts = sensors.shift_counts(counts, sensors.encoder(plant.psi, params.resolution[ep], Jax))
            enc, rate = self._read(params, ep, k1, plant, state.encoder, then if counts else None)
            return core.Reading(u, enc, rate, plant.psi, (plant, counts))

        moved = params.segment[ep, k1] != params.segment[ep, k]
        track, _, rew, _, _, r = core.period(
            state.track,
            params.reference[ep, k1],
            moved,
            jnp.asarray(action, dtype=jnp.float64),
            hold,
            coef.vmax,
            self.dt,
            self.weights,
            Jax,
        )
        plant, counts = r.plant
        new = JaxState(ep, k1, plant, r.encoder, r.rate, track, r.applied, rew, counts)
        return new, k1 >= self.n_steps

    def step_and_reset(self, params: BankArrays, state: JaxState, action: Any) -> tuple[JaxState, Any, Any]:
        """One period of a batch with an automatic reset: the state after it, the reward, and where episodes ended.

        A row whose episode ends (truncation) starts its next one at once, as Gymnasium's
        ``SAME_STEP`` autoreset does: row ``i`` of ``n`` runs the bank's episodes ``i``,
        ``i + n``, ``i + 2n``, ... (modulo the bank's size).
        """
        new, done = self.step(params, state, action)
        rows = jnp.size(new.episode)

        def reset(s: JaxState) -> JaxState:
            fresh = self.initial(params, (s.episode + rows) % self.num_episodes)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), fresh, s)

        # most periods end no episode: the resets' work only where some row needs it
        # (a traced branch; under vmap both sides run, masked)
        return jax.lax.cond(jnp.any(done), reset, lambda s: s, new), new.reward, done

    def observation(self, state: JaxState) -> Any:
        """The observation: float32, its last axis in the order of :data:`~halfquad_gym.task.OBS_NAMES`."""
        return core.observe(state.track, state.encoder, state.gyro, Jax)


class HalfQuadYawFuncEnv(FuncEnv):
    """``HalfQuadYaw-v1`` as a Gymnasium ``FuncEnv`` (the ``phys2d`` pattern), on an episode bank.

    Wrap it with ``gymnasium.envs.functional_jax_env.FunctionalJaxEnv`` (one env) or
    ``FunctionalJaxVectorEnv`` (a batch, ``vmap``-ed), with
    ``max_episode_steps=bank.n_steps``: the task has no terminal state.  Each
    ``initial`` draws an episode of the bank uniformly from its key.

    Parameters
    ----------
    bank : EpisodeBank
        The episodes to draw from (:meth:`EpisodeBank.draw`).
    """

    def __init__(self, bank: EpisodeBank) -> None:
        self.core = JaxYaw(bank)
        self.observation_space = observation_space_of(bank)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        super().__init__()

    def get_default_params(self, **kwargs: Any) -> BankArrays:
        return self.core.params

    # FunctionalJaxVectorEnv resets rows with ``state.at[rows].set(...)``: the state is one
    # float64 array (the fields of a JaxState, its ints exact as floats)
    def initial(self, rng: Any, params: BankArrays | None = None) -> Any:
        params = self.core.params if params is None else params
        episode = jax.random.randint(rng, (), 0, self.core.num_episodes)
        return pack(self.core.initial(params, episode))

    def transition(self, state: Any, action: Any, rng: Any = None, params: BankArrays | None = None) -> Any:
        params = self.core.params if params is None else params
        return pack(self.core.step(params, unpack(state), jnp.reshape(action, ()))[0])

    def observation(self, state: Any, rng: Any = None, params: BankArrays | None = None) -> Any:
        return self.core.observation(unpack(state))

    def reward(
        self, state: Any, action: Any, next_state: Any, rng: Any = None, params: BankArrays | None = None
    ) -> Any:
        return unpack(next_state).reward

    def terminal(self, state: Any, rng: Any = None, params: BankArrays | None = None) -> Any:
        return jnp.asarray(False)

    def state_info(self, state: Any, params: BankArrays | None = None) -> dict:
        s = unpack(state)
        return {
            "yaw": s.plant.psi,
            "yaw_rate": s.plant.omega,
            "reference": s.track.reference,
            "voltage": s.voltage,
            "time": s.k * self.core.dt,
        }


def pack(state: JaxState) -> Any:
    """A :class:`JaxState` as one float64 array (its fields on the last axis)."""
    leaves = jax.tree_util.tree_leaves(state)
    return jnp.stack([jnp.asarray(x, dtype=jnp.float64) for x in leaves], axis=-1)


def unpack(packed: Any) -> JaxState:
    """The :class:`JaxState` of :func:`pack`."""
    x = [packed[..., i] for i in range(packed.shape[-1])]
    episode, k = x[0].astype(jnp.int32), x[1].astype(jnp.int32)
    t = 7 + len(core.Track._fields)  # the track's fields follow the plant's and the two readings
    return JaxState(
        episode, k, dynamics.PlantState(*x[2:5]), x[5], x[6], core.Track(*x[7:t]), x[t], x[t + 1], tuple(x[t + 2 :])
    )


def observation_space_of(bank: EpisodeBank) -> Any:
    """The observation space of the bank's episodes (that of the profile's nominal sensors)."""
    high = bank.observation_high.astype(np.float32)
    return spaces.Box(-high, high, shape=(len(OBS_NAMES),), dtype=np.float32)


def gymnax_env(bank: EpisodeBank, action_dtype: Any = jnp.float32) -> Any:
    """The task on ``bank`` with gymnax's ``Environment`` interface (``reset(key, params)``,
    ``step(key, state, action, params)``, with gymnax's automatic reset at the episode's end).

    ``action_dtype`` is the action space's (float32 by default, as the learners' networks).
    A learner that adds float64 noise to its actions under ``jax_enable_x64`` (rejax's TD3)
    needs float64, so that its sampled and its noisy actions are of one type.

    Needs ``gymnax`` (the ``jax-train`` extra).  Its ``done`` is the truncation after
    ``bank.n_steps`` periods: the task has no terminal state.
    """
    with renderer_imports_deferred():  # gymnax's Pong imports seaborn for a renderer
        from gymnax.environments import environment
        from gymnax.environments import spaces as gymnax_spaces

    yaw = JaxYaw(bank)
    high = np.asarray(bank.observation_high, dtype=np.float32)

    class HalfQuadYawGymnax(environment.Environment):
        """``HalfQuadYaw-v1`` on an episode bank, as a gymnax environment."""

        core = yaw

        @property
        def default_params(self) -> BankArrays:
            return yaw.params

        def step_env(self, key: Any, state: JaxState, action: Any, params: BankArrays) -> tuple:
            new, done = yaw.step(params, state, jnp.reshape(action, ()))
            # the learner's networks are float32: so are the reward and the observation it sees
            return (
                jax.lax.stop_gradient(yaw.observation(new)),
                jax.lax.stop_gradient(new),
                new.reward.astype(jnp.float32),
                done,
                {"discount": jnp.where(done, 0.0, 1.0)},
            )

        def reset_env(self, key: Any, params: BankArrays) -> tuple:
            state = yaw.initial(params, jax.random.randint(key, (), 0, yaw.num_episodes))
            return yaw.observation(state), state

        def get_obs(self, state: JaxState, params: BankArrays | None = None, key: Any = None) -> Any:
            return yaw.observation(state)

        def is_terminal(self, state: JaxState, params: BankArrays) -> Any:
            return state.k >= yaw.n_steps

        @property
        def name(self) -> str:
            return "HalfQuadYaw-v1"

        @property
        def num_actions(self) -> int:
            return 1

        def action_space(self, params: BankArrays | None = None) -> Any:
            return gymnax_spaces.Box(-1.0, 1.0, (1,), action_dtype)

        def observation_space(self, params: BankArrays | None = None) -> Any:
            return gymnax_spaces.Box(-high, high, (len(OBS_NAMES),), jnp.float32)

    return HalfQuadYawGymnax()
