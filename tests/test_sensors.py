import math

import numpy as np
import pytest

from halfquad_gym import sensors
from halfquad_gym.backend import Floats
from halfquad_gym.params import get_profile
from halfquad_gym.streams import normal_at


def test_encoder_quantises_to_nearest_count():
    q = get_profile("lab").nominal.encoder_resolution
    psi = np.random.default_rng(0).uniform(-10, 10, 10000)
    meas = sensors.encoder(psi, q)
    assert np.all(np.abs(meas - psi) <= q / 2 + 1e-15)
    assert np.allclose(meas / q, np.round(meas / q))
    assert all(sensors.encoder(float(x), q) == m for x, m in zip(psi[:200], meas[:200], strict=True))
    # per-plant resolutions (one ideal encoder among them) in one call
    qs = np.where(np.arange(psi.size) % 3 == 0, 0.0, q)
    mixed = sensors.encoder(psi, qs)
    assert np.array_equal(mixed[qs > 0], meas[qs > 0]) and np.array_equal(mixed[qs == 0], psi[qs == 0])
    assert sensors.encoder(0.123, 0.0) == 0.123


def test_gyro_bias_and_noise_statistics():
    """The gyro adds the bias and std times the episode's standard-normal draws."""
    w = np.zeros(200000)
    z = normal_at(np.full(w.size, 12345, dtype=np.uint64), np.arange(w.size, dtype=np.uint64))
    g = sensors.gyro(w, 0.01, 0.005, 8.0, z)
    assert g.mean() == pytest.approx(0.01, abs=1e-4)
    assert g.std() == pytest.approx(0.005, rel=0.02)
    np.testing.assert_array_equal(g, 0.01 + 0.005 * z)
    single = [sensors.gyro(0.0, 0.01, 0.005, 8.0, normal_at(12345, k, Floats)) for k in range(2000)]
    np.testing.assert_array_max_ulp(np.array(single), g[:2000], maxulp=4)


def test_gyro_saturates_at_full_scale():
    fs = math.radians(500)
    assert sensors.gyro(20.0, 0.0, 0.0, fs, 0.0) == fs
    assert np.all(sensors.gyro(np.array([-20.0, 20.0]), 0.0, 0.01, fs, np.array([0.5, -0.5])) == [-fs, fs])


def test_bias_is_std_times_the_draw():
    lab, ideal = get_profile("lab").nominal, get_profile("ideal").nominal
    b = sensors.gyro_bias([lab, ideal], np.array([1.5, 2.0]))
    assert b[0] == 1.5 * lab.gyro_bias_std != 0.0 and b[1] == 0.0


def test_encoder_velocity_is_the_count_difference_per_second_and_saturates():
    """Whole counts over the window, per second: 0 at rest, steps of resolution / window."""
    q, window = get_profile("lab").nominal.encoder_resolution, 0.02
    counts = sensors.encoder(np.array([0.0, 0.0, 3 * q, -7 * q, 1e3]), q)
    then = np.zeros(5)
    v = sensors.encoder_velocity(counts, then, window, math.radians(500))
    np.testing.assert_allclose(v[:4], [0.0, 0.0, 3 * q / window, -7 * q / window], rtol=1e-15)
    assert v[4] == math.radians(500)  # bounded as the gyro's reading
    assert sensors.encoder_velocity(5 * q, 2 * q, window, 10.0, Floats) == pytest.approx(3 * q / window, rel=1e-15)


def test_read_takes_the_rate_from_the_encoder_where_a_row_has_a_window_and_the_gyro_elsewhere():
    from halfquad_gym.backend import Arrays

    q = get_profile("lab").nominal.encoder_resolution
    psi, omega = np.array([10.2 * q, 10.2 * q]), np.array([0.5, 0.5])
    window = np.array([0.04, 0.0])
    enc, rate = sensors.read(
        psi, omega, q, 0.01, 0.0, 9.0, 0.0, Arrays, counts_then=np.array([4 * q, 4 * q]), window=window
    )
    np.testing.assert_array_equal(enc, [10 * q, 10 * q])
    assert rate[0] == pytest.approx(6 * q / 0.04, rel=1e-15)  # counts, not the true rate nor the bias
    assert rate[1] == 0.5 + 0.01  # the gyro's
    # an encoder glitch corrupts the encoder's read, not the card's own count of it
    _, glitched = sensors.read(
        psi,
        omega,
        q,
        0.0,
        0.0,
        9.0,
        0.0,
        Arrays,
        offset=np.array([0.3, 0.3]),
        counts_then=np.array([4 * q, 4 * q]),
        window=window,
    )
    assert glitched[0] == rate[0]


def test_velocity_periods_rounds_the_window_to_whole_periods_and_refuses_two_windows():
    assert sensors.velocity_periods([0.0, 0.0], 0.02) == 0
    assert sensors.velocity_periods([0.02, 0.0], 0.02) == 1
    assert sensors.velocity_periods([0.02], 0.002) == 10
    assert sensors.velocity_periods([0.005], 0.02) == 1  # at least one period
    with pytest.raises(ValueError, match=r"velocity_window differ \(\[0.02, 0.04\] s\)"):
        sensors.velocity_periods([0.02, 0.04], 0.02)
