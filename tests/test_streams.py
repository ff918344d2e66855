"""Per-episode random streams: one record per (policy, profile, test, plant, seed), however it is run."""

import numpy as np
import pytest
from close import assert_record_agrees, assert_records_agree
from scipy import stats

from baselines import make_baseline
from halfquad_gym.backend import Floats
from halfquad_gym.benchmark import randomized_params, run_protocol, run_suite, run_validation
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.params import get_profile
from halfquad_gym.streams import STREAMS, Episodes, cos_turn32, episode_seed, normal_at, uniform_at


def _same_records(a, b, tests=None):
    """Records of the same tests agree to the ulp-level rounding of two code paths (tests/close.py)."""
    ra = {(r["test"], r["draw"]): r for r in a.records}
    rb = {(r["test"], r["draw"]): r for r in b.records}
    keys = set(ra) & set(rb) if tests is None else {k for k in ra if k[0] in tests}
    assert keys
    for k in keys:
        assert_record_agrees(ra[k], rb[k], ignore=("profile",))  # a single env on plant i of randomized runs "lab"
    return len(keys)


def test_splitmix_bits_are_the_reference_sequence():
    """Draw j of a stream is SplitMix64's output j from the key, as its published C code computes."""

    def splitmix64(state):  # Vigna's reference implementation, in Python ints
        while True:
            state = (state + 0x9E3779B97F4A7C15) & (2**64 - 1)
            z = state
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & (2**64 - 1)
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & (2**64 - 1)
            yield z ^ (z >> 31)

    key = 0x123456789ABCDEF
    gen = splitmix64(key)
    ref = [next(gen) for _ in range(20)]
    got = uniform_at(np.full(20, key, dtype=np.uint64), np.arange(20, dtype=np.uint64))
    np.testing.assert_array_equal(got, [(z >> 11) * 2.0**-53 for z in ref])
    assert [uniform_at(key, j, Floats) for j in range(20)] == [(z >> 11) * 2.0**-53 for z in ref]


def test_noise_is_standard_normal_and_the_same_on_both_backends():
    keys = Episodes.of(range(4)).key("noise")
    k = np.arange(50000, dtype=np.uint64)
    z = np.concatenate([normal_at(np.full(k.size, key), k) for key in keys])
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 0.01  # successive samples
    one = z[:50000]
    assert abs(np.corrcoef(one, z[50000:100000])[0, 1]) < 0.02  # two episodes' streams
    floats = np.array([normal_at(int(keys[0]), j, Floats) for j in range(2000)])
    np.testing.assert_array_max_ulp(floats, one[:2000], maxulp=4)


def test_the_noise_cosine_is_within_about_2_53_of_the_exact_cosine():
    """cos_turn32 against a 64-bit-mantissa reference (long double, where the platform has one),
    at random turns, at every table angle and at the ends of each table interval: within 2**-53 (absolute)
    to 1 %, the reference's own error and the series' included; numpy's cosine of the rounded angle,
    which the noise used before, is further off (6.4e-16)."""
    if np.finfo(np.longdouble).nmant < 63:
        pytest.skip("needs an 80- or 128-bit long double for the reference")
    rng = np.random.default_rng(3)
    edges = np.arange(4096, dtype=np.uint64) << np.uint64(20)
    m = np.concatenate([rng.integers(0, 2**32, size=200_000, dtype=np.uint64), edges, edges + np.uint64(2**20 - 1)])
    ld = np.longdouble
    pi = ld("3.14159265358979323846264338327950288")
    exact = np.cos(ld(2) * pi * m.astype(ld) / ld(2**32))
    assert float(np.max(np.abs(cos_turn32(m).astype(ld) - exact))) <= 1.01 * 2.0**-53
    libm = np.cos(2.0 * np.pi * (m.astype(float) * 2.0**-32))
    assert float(np.max(np.abs(libm.astype(ld) - exact))) > 2 * 2.0**-53


def test_the_noise_cosine_is_the_same_on_floats_and_arrays_and_whatever_the_decimal_context():
    """The same IEEE operations on one float and on arrays give the same bits; the table is built in a
    decimal context of its own, so a caller's decimal precision does not change it."""
    import decimal

    from halfquad_gym import streams

    m = np.random.default_rng(4).integers(0, 2**32, size=3000, dtype=np.uint64)
    floats = np.array([cos_turn32(int(x), Floats) for x in m.tolist()])
    np.testing.assert_array_max_ulp(floats, cos_turn32(m), maxulp=0)
    with decimal.localcontext(decimal.Context(prec=12)):
        low = streams._turn_tables()
    np.testing.assert_array_max_ulp(np.stack(low), np.stack([streams._COS_TABLE, streams._SIN_TABLE]), maxulp=0)


def test_row_draws_serve_numpy_shapes_and_each_row_alone():
    eps = Episodes.of([5, 6, 7])
    d = eps.draws("plant")
    a = d.uniform(2.0, 3.0, (3, 4))
    b = d.standard_normal()
    assert a.shape == (3, 4) and np.all((a >= 2.0) & (a < 3.0)) and b.shape == (3,)
    alone = eps.row(1).draws("plant")
    # a row drawn alone and in a batch of 3: two array lengths, so to a few ulp (numpy's log and cos kernels)
    np.testing.assert_array_max_ulp(alone.uniform(2.0, 3.0, (1, 4))[0], a[1], maxulp=4)
    np.testing.assert_array_max_ulp(alone.standard_normal()[0], b[1], maxulp=4)
    with pytest.raises(ValueError, match="size must start with 3"):
        d.random((2, 4))
    assert len(STREAMS) == eps.keys.shape[1] and len(set(eps.keys.ravel().tolist())) == eps.keys.size


def test_episode_seeds_are_keyed_and_checked():
    assert episode_seed(0, "lab_square", 0) != episode_seed(1, "lab_square", 0) != episode_seed(0, "lab_square", 1)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="non-negative integers or strings"):
            episode_seed(0, bad)
    with pytest.raises(ValueError, match="non-negative integer"):
        Episodes.of([-3])
    with pytest.raises(ValueError, match="expected 2 episode seed"):
        Episodes.coerce([1, 2, 3], 2)


@pytest.mark.parametrize("profile", ["lab", "randomized"])
def test_a_test_scores_the_same_alone_in_the_protocol_and_in_a_larger_grid(profile):
    """The issue's case: lqi's step_+45 on lab moved with --steps-deg.  Now a test's record
    is the same alone, in the default protocol and in a grid of more steps and starts."""
    default = run_protocol(make_baseline("lqi"), profile, record=False)
    alone = run_protocol(make_baseline("lqi"), profile, steps_deg=(45,), record=False)
    grid = run_protocol(
        make_baseline("lqi"), profile, steps_deg=(10, 45, 90, 120, 180), start_yaws_deg=(0.0, 30.0), record=False
    )
    assert _same_records(alone, default) == (3 if profile == "lab" else 60)
    assert _same_records(default, grid) == len(default.records)
    other = run_protocol(make_baseline("lqi"), profile, seed=1, record=False)
    assert any(a["iae"] != b["iae"] for a, b in zip(default.records, other.records, strict=True))


def test_single_env_equals_the_batched_pass_on_lab():
    for name in ("lqi", "kalman-lqi"):
        batched = run_protocol(make_baseline(name), "lab")
        single = run_protocol(make_baseline(name), env=HalfQuadYawEnv(profile="lab", episode_seconds=20.0))
        assert _same_records(single, batched) == 7
        np.testing.assert_array_max_ulp(single.series["yaw"], batched.series["yaw"], maxulp=8)


def test_single_env_equals_the_batched_pass_on_randomized_plants():
    """A single env on plant i of the randomized set, keyed as plant i, scores what the batched pass does."""
    batched = run_protocol(make_baseline("lqi"), "randomized")
    plants = randomized_params(get_profile("randomized"))
    for i in (0, 13):
        env = HalfQuadYawEnv(profile="lab", params=plants[i], episode_seconds=20.0)
        single = run_protocol(make_baseline("lqi"), env=env, draw=i)
        assert _same_records(single, batched) == 7
        rows = [j for j, r in enumerate(batched.records) if r["draw"] == i]
        np.testing.assert_array_max_ulp(single.series["yaw"], batched.series["yaw"][rows], maxulp=8)
    with pytest.raises(ValueError, match="draw= names the draw of env='s plant"):
        run_protocol(make_baseline("lqi"), "randomized", draw=0)


def test_every_suite_runs_through_a_single_env_as_batched():
    """run_protocol is run_suite("protocol"), and the single-env path serves the other suites too."""
    lqi = make_baseline("lqi")
    assert assert_records_agree(run_protocol(lqi, "lab").records, run_suite(lqi, "protocol", "lab").records) == 7
    for suite in ("disturbance", "tracking"):
        batched = run_suite(make_baseline("lqi"), suite, "lab")
        single = run_suite(make_baseline("lqi"), suite, env=HalfQuadYawEnv(profile="lab", episode_seconds=20.0))
        assert _same_records(single, batched) == len(batched.records) > 0
        np.testing.assert_array_max_ulp(single.series["yaw"], batched.series["yaw"], maxulp=8)
    with pytest.raises(ValueError, match="shape the protocol's steps; the tracking suite has none"):
        run_suite(lqi, "tracking", steps_deg=(30,))
    allowed = r"allowed: \['protocol', 'disturbance', 'tracking'\]"
    with pytest.raises(ValueError, match=r"unknown suite 'validation'; " + allowed):
        run_suite(lqi, "validation")


def test_suites_and_validation_key_their_own_episodes():
    """The disturbance suite's noise does not depend on its row either, and validation
    records are reproducible run to run."""
    full = run_suite(make_baseline("lqi"), "disturbance", "lab", record=False)
    again = run_suite(make_baseline("lqi"), "disturbance", "lab", record=False)
    assert _same_records(full, again) == len(full.records)
    v1 = run_validation(make_baseline("lqi"), "lab")
    v2 = run_validation(make_baseline("lqi"), "lab")
    assert _same_records(v1, v2) == len(v1.records)


def test_row_draws_are_numpy_like_enough_for_the_plant_and_reference_draws():
    """The randomised plants of a batch are those of each episode alone."""
    from halfquad_gym.plant import SimulatedPlant

    p = SimulatedPlant("randomized", 0.02, num=4)
    p.reset(np.zeros(4), [1, 2, 3, 4])
    q = SimulatedPlant("randomized", 0.02)
    q.reset(0.0, 3)
    assert p.row_params[2] == q.params and p.row_params[1] != q.params
    assert p.bias[2] == q.bias
