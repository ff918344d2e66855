"""The JAX environment runs the numpy environment's formulas: same episodes, same numbers.

The reference is :class:`~halfquad_gym.vector.HalfQuadYawVectorEnv` on the same seeds.
Two comparisons:

* one period from the same state (the numpy env's, handed to JAX): the new state, the
  readings and the reward agree to a few ulp of their scale (XLA's ``exp`` and
  ``log1p`` round differently from numpy's, by an ulp);
* whole episodes, each side running free: the yaw stays within 1e-12 rad, and the
  float32 observations are the same (the encoder rounds to the same count, but on a
  rare sample where the yaw sits on a count's edge).

Covered: every profile (stick-slip friction on ``lab``, the lag on ``aero2``, drawn
plants on the randomised ones), every reference kind, and every disturbance kind.
"""

from __future__ import annotations

import numpy as np
import pytest
from close import scaled_ulps

jax_env = pytest.importorskip("halfquad_gym.jax_env", reason="needs the jax extra")

from halfquad_gym import core, dynamics  # noqa: E402
from halfquad_gym.backend import Arrays  # noqa: E402
from halfquad_gym.backend_jax import Jax, jax, jnp  # noqa: E402
from halfquad_gym.vector import HalfQuadYawVectorEnv  # noqa: E402

EpisodeBank, JaxYaw, JaxState = jax_env.EpisodeBank, jax_env.JaxYaw, jax_env.JaxState

DISTURBANCES = [
    {"kind": "torque_step", "torque": [-0.02, 0.02], "start": [0.5, 3.0], "duration": 1.0},
    {"kind": "torque_impulse", "impulse": 0.004, "time": [0.5, 3.0]},
    {"kind": "random_torque", "std": 0.01, "bandwidth": 2.0},
    {"kind": "gyro_bias_step", "bias": 0.05, "start": 2.0},
    {"kind": "encoder_glitch", "probability": 0.05, "size": 0.02, "start": 1.0, "duration": 2.0},
    {"kind": "encoder_drop", "probability": 0.1, "start": 1.0, "duration": 2.0},
]

#: (profile, reference, disturbance): every profile, reference kind and disturbance kind at least once
CASES = [
    ("ideal", "random_steps", None),
    ("lab", "random_steps", None),
    ("lab", "step", DISTURBANCES[:3]),
    ("lab", "sine", DISTURBANCES[3:]),
    ("randomized", "lab_square", None),
    ("aero2", "lab_square", None),
    ("aero2", "ramp", DISTURBANCES[:2]),
    ("aero2-randomized", "random_steps", None),
]
N = 24


def actions(n_steps: int, seed: int = 1) -> np.ndarray:
    """Piecewise-constant actions, zero a third of the time: the yaw moves, reverses, stops and sticks."""
    rng = np.random.default_rng(seed)
    held = 5
    a = rng.uniform(-0.5, 0.5, (n_steps // held + 1, N)) * (rng.random((n_steps // held + 1, N)) < 0.67)
    return np.repeat(a, held, axis=0)[:n_steps]


def state_of(env: HalfQuadYawVectorEnv) -> JaxState:
    """The numpy vector env's state, as the JAX env's."""
    arr = [jnp.asarray(x) for x in env.plant.state]
    # the encoder velocity's history: the numpy plant keeps the counts of the window's start too
    history = () if env.plant._counts is None else tuple(jnp.asarray(c) for c in env.plant._counts[1:])
    return JaxState(
        jnp.arange(env.num_envs, dtype=jnp.int32),
        jnp.asarray(env._k, dtype=jnp.int32),
        dynamics.PlantState(*arr),
        jnp.asarray(env.plant.meas[0]),
        jnp.asarray(env.plant.meas[1]),
        core.Track(*(jnp.asarray(x) for x in env._track)),
        jnp.asarray(env._voltage),
        jnp.zeros(env.num_envs),
        history,
    )


def pair(profile: str, reference: str, disturbance: object, seconds: float, **more: object) -> tuple:
    kw = dict(profile=profile, schedule=reference, disturbance=disturbance, episode_seconds=seconds, **more)
    seeds = list(range(40, 40 + N))
    env = HalfQuadYawVectorEnv(num_envs=N, **kw)
    obs, _ = env.reset(seed=seeds)
    return env, obs, JaxYaw(EpisodeBank.draw(seeds, **kw))


@pytest.mark.parametrize("profile,reference,disturbance", CASES)
def test_one_period_agrees_to_a_few_ulp(profile: str, reference: str, disturbance: object) -> None:
    check_one_period(profile, reference, disturbance)


def velocity_profile(tmp_path: object, base: str, window: float) -> str:
    """A profile file: ``base`` whose rate is read by the encoder's velocity over ``window`` s."""
    import dataclasses

    from halfquad_gym.params import get_profile

    path = f"{tmp_path}/{base}_velocity.json"
    dataclasses.replace(get_profile(base).nominal, velocity_window=window).save(path)
    return path


@pytest.mark.parametrize("base,window,disturbance", [("lab", 0.02, DISTURBANCES[3:]), ("aero2", 0.04, None)])
def test_one_period_agrees_with_the_encoder_velocity(
    tmp_path: object, base: str, window: float, disturbance: object
) -> None:
    """The rate from the encoder's count difference, over one and over two periods, with the
    sensor faults (which corrupt the encoder's read, not the card's count)."""
    check_one_period(velocity_profile(tmp_path, base, window), "random_steps", disturbance)


def check_one_period(profile: str, reference: str, disturbance: object) -> None:
    env, obs0, y = pair(profile, reference, disturbance, 4.0)
    assert np.array_equal(np.asarray(y.observation(y.initial(y.params, jnp.arange(N)))), obs0)
    step = jax.jit(lambda s, a: y.step(y.params, s, a)[0])
    acts = actions(env.n_steps)
    worst = {k: 0.0 for k in ("psi", "omega", "thrust", "encoder", "gyro", "reward")}
    stuck = moving_events = 0
    for a in acts:
        s1 = step(state_of(env), jnp.asarray(a))
        obs, rew, _, _, info = env.step(a[:, None])
        got = {
            "psi": s1.plant.psi,
            "omega": s1.plant.omega,
            "thrust": s1.plant.thrust,
            "encoder": s1.encoder,
            "gyro": s1.gyro,
            "reward": s1.reward,
        }
        want = {
            "psi": info["yaw"],
            "omega": info["yaw_rate"],
            "thrust": env.plant.state.thrust,
            "encoder": info["measured_yaw"],
            "gyro": env.plant.meas[1],
            "reward": rew,
        }
        for k in worst:
            worst[k] = max(worst[k], scaled_ulps(got[k], want[k]))
        np.testing.assert_allclose(np.asarray(y.observation(s1)), obs, rtol=2e-7, atol=1e-7)
        stuck += int(np.sum(info["yaw_rate"] == 0.0))
        moving_events += int(np.sum((info["yaw_rate"] != 0.0) & (np.abs(info["yaw_rate"]) < 0.05)))
    # the thrust voltage of a roll-off, v0 tanh(u / v0), carries XLA's tanh (within 4 ulp of libm's) times v0
    assert worst.pop("thrust") <= 16.0
    assert max(worst.values()) <= 4.0, worst
    if profile != "ideal":  # the friction's events were exercised: periods that end stuck
        assert stuck > N
    assert moving_events > 0


@pytest.mark.parametrize("profile,reference,disturbance", CASES[1::2])
def test_whole_episodes_agree(profile: str, reference: str, disturbance: object) -> None:
    check_whole_episodes(profile, reference, disturbance)


def test_whole_episodes_agree_with_the_encoder_velocity(tmp_path: object) -> None:
    check_whole_episodes(velocity_profile(tmp_path, "aero2", 0.02), "lab_square", None)


def test_whole_episodes_agree_with_training_s_shaping_terms() -> None:
    """The hold, overshoot and late-peak terms, whose state (the approach side, the time
    since the setpoint changed, the peak) the track carries across the episode."""
    check_whole_episodes(
        "aero2-randomized", "random_steps", None, reward_weights={"hold": 0.25, "overshoot": 0.1, "late": 0.5}
    )


def check_whole_episodes(profile: str, reference: str, disturbance: object, **more: object) -> None:
    env, _, y = pair(profile, reference, disturbance, 20.0, **more)
    acts = actions(env.n_steps, seed=2)

    def run(state: JaxState, acts: object) -> tuple:
        def period(s: JaxState, a: object) -> tuple:
            s, _ = y.step(y.params, s, a)
            return s, (s.plant.psi, s.reward, y.observation(s))

        return jax.lax.scan(period, state, acts)[1]

    psi, rew, obs = jax.jit(run)(y.initial(y.params, jnp.arange(N)), jnp.asarray(acts))
    want_psi, want_rew, want_obs = [], [], []
    for a in acts:
        o, r, _, trunc, info = env.step(a[:, None])
        want_psi.append(info["yaw"])
        want_rew.append(r)
        want_obs.append(o)
    assert trunc.all()
    np.testing.assert_allclose(np.asarray(psi), np.array(want_psi), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(rew), np.array(want_rew), rtol=0, atol=1e-11)
    same = np.isclose(np.asarray(obs), np.array(want_obs), rtol=2e-7, atol=1e-7)
    assert same.mean() >= 0.999, f"{(~same).sum()} observation entries differ"


def test_vmap_of_one_env_is_the_batch_and_runs_are_deterministic() -> None:
    _, _, y = pair("lab", "random_steps", DISTURBANCES[:1], 2.0)
    acts = jnp.asarray(actions(y.n_steps))

    def one(ep: object, a: object) -> object:  # one env: 0-d arrays
        def period(s: JaxState, x: object) -> tuple:
            s, _ = y.step(y.params, s, x)
            return s, s.plant.psi

        return jax.lax.scan(period, y.initial(y.params, ep), a)[1]

    vmapped = jax.jit(jax.vmap(one, in_axes=(0, 1), out_axes=1))(jnp.arange(N), acts)
    batch = jax.jit(
        lambda e, a: jax.lax.scan(lambda s, x: (y.step(y.params, s, x)[0],) * 2, y.initial(y.params, e), a)[1].plant.psi
    )(jnp.arange(N), acts)
    assert scaled_ulps(vmapped, batch) <= 4.0
    again = jax.jit(jax.vmap(one, in_axes=(0, 1), out_axes=1))(jnp.arange(N), acts)
    assert np.array_equal(np.asarray(vmapped), np.asarray(again))  # the same program, the same numbers


def test_step_and_reset_walks_the_bank() -> None:
    bank = EpisodeBank.draw(range(6), profile="lab", episode_seconds=0.1)  # 5 periods per episode
    y = JaxYaw(bank)
    state = y.initial(y.params, jnp.arange(3))
    step = jax.jit(lambda s: y.step_and_reset(y.params, s, jnp.zeros(3)))
    for k in range(1, 5):
        state, _, done = step(state)
        assert not np.asarray(done).any() and np.asarray(state.k).tolist() == [k] * 3
    state, _, done = step(state)
    assert np.asarray(done).all()
    assert np.asarray(state.episode).tolist() == [3, 4, 5] and np.asarray(state.k).tolist() == [0, 0, 0]
    start = y.initial(y.params, jnp.arange(3, 6))
    for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(start), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_solve_gives_nan_where_numpy_raises() -> None:
    """A row the bounded loop cannot finish is NaN under jit; numpy raises."""

    def never(P: object, args: tuple, state: tuple, xp: object) -> tuple:
        (x,) = state
        return (x + 1.0,), x > 1e9, (x,)

    def halfway(P: object, args: tuple, state: tuple, xp: object) -> tuple:
        (x,) = state
        return (x + 1.0,), x >= args[0], (x,)

    class Shared:  # coefficients that every row shares
        def take(self, rows: object) -> Shared:
            return self

    P = Shared()
    x0 = np.array([0.0, 0.0])
    with pytest.raises(RuntimeError, match="did not finish"):
        Arrays.solve(never, P, (), (x0,), 5, "did not finish")
    (out,) = jax.jit(lambda x: Jax.solve(never, P, (), (x,), 5, "did not finish"))(jnp.asarray(x0))
    assert np.isnan(np.asarray(out)).all()
    (a,) = Arrays.solve(halfway, P, (np.array([2.0, 3.0]),), (x0,), 5, "")
    (j,) = jax.jit(lambda x, n: Jax.solve(halfway, P, (n,), (x,), 5, ""))(jnp.asarray(x0), jnp.array([2.0, 3.0]))
    assert a.tolist() == [2.0, 3.0] == np.asarray(j).tolist()


def test_ecosystem_adapters_run_the_same_task() -> None:
    """FunctionalJaxEnv, FunctionalJaxVectorEnv and gymnax's interface step the same episodes."""
    gymnasium_jax = pytest.importorskip("gymnasium.envs.functional_jax_env")
    bank = EpisodeBank.draw(range(4), profile="lab", episode_seconds=0.5)
    env = gymnasium_jax.FunctionalJaxEnv(jax_env.HalfQuadYawFuncEnv(bank))
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,) and env.observation_space.contains(np.asarray(obs))
    ep = int(np.flatnonzero(np.isclose(np.asarray(bank.arrays.yaw0), float(info["yaw"])))[0])
    y = JaxYaw(bank)
    ref = y.initial(y.params, jnp.asarray(ep))
    for _ in range(3):
        obs, r, term, trunc, info = env.step(np.array([0.4], dtype=np.float32))
        ref, _ = y.step(y.params, ref, jnp.asarray(np.float32(0.4), dtype=jnp.float64))  # what the env passes
        assert float(r) == float(ref.reward) and not bool(term)
    venv = gymnasium_jax.FunctionalJaxVectorEnv(
        jax_env.HalfQuadYawFuncEnv(bank), num_envs=3, max_episode_steps=bank.n_steps
    )
    venv.reset(seed=0)
    truncs = [np.asarray(venv.step(np.full((3, 1), 0.2, np.float32))[3]) for _ in range(bank.n_steps)]
    assert truncs[-1].all() and not np.any(truncs[:-1])
    if pytest.importorskip("gymnax", reason="needs the jax-train extra"):
        g = jax_env.gymnax_env(bank)
        key = jax.random.PRNGKey(0)
        obs, state = jax.jit(g.reset)(key, g.default_params)
        obs2, state2, r, done, _ = jax.jit(g.step)(key, state, jnp.array([0.3]), g.default_params)
        direct, _ = y.step(y.params, state, jnp.asarray(0.3))
        assert float(r) == pytest.approx(float(direct.reward), rel=1e-6) and obs2.dtype == jnp.float32


def test_bank_refuses_no_seeds() -> None:
    with pytest.raises(ValueError, match="at least one seed"):
        EpisodeBank.draw([], profile="lab")


def test_gymnax_imports_without_seaborn_and_seaborn_still_works() -> None:
    """gymnax's Pong imports seaborn (and scipy.stats, pandas) for a renderer: deferred, gymnax imports without
    loading it; seaborn and its submodules imported afterwards are the real ones (one FacetGrid class), and
    Pong's stand-in answers with the same objects at its first use."""
    import subprocess
    import sys

    pytest.importorskip("gymnax")
    pytest.importorskip("seaborn")
    code = (
        "import importlib.util, sys\n"
        "from halfquad_gym.extras import renderer_imports_deferred\n"
        "with renderer_imports_deferred():\n"
        "    assert importlib.util.find_spec('seaborn') is not None\n"
        "    import gymnax, gymnax.environments.misc.pong as pong\n"
        "assert 'seaborn' not in sys.modules and 'scipy.stats' not in sys.modules\n"
        "import seaborn.axisgrid, seaborn\n"
        "assert seaborn.FacetGrid is seaborn.axisgrid.FacetGrid and type(seaborn).__name__ == 'module'\n"
        "assert pong.sns.color_palette is seaborn.color_palette and len(pong.sns.color_palette('cubehelix', 3)) == 3\n"
        "with renderer_imports_deferred():\n"
        "    assert sys.modules['seaborn'] is seaborn  # already imported: left as it is\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]


def test_the_noise_on_jax_is_numpy_s() -> None:
    """normal_at (Box-Muller with the table cosine) under jit on the JAX backend draws numpy's noise, to a few ulp
    (the JAX environment takes its noise from numpy's draw; this is the backend's own)."""
    from halfquad_gym.streams import normal_at

    keys = np.random.default_rng(5).integers(0, 2**63, size=4096, dtype=np.uint64)
    k = np.arange(4096, dtype=np.uint64)
    on_jax = np.asarray(jax.jit(lambda a, b: normal_at(a, b, Jax))(jnp.asarray(keys), jnp.asarray(k)))
    np.testing.assert_array_max_ulp(on_jax, normal_at(keys, k), maxulp=4)
