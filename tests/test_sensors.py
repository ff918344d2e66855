import math

import numpy as np
import pytest

from halfquad_gym import sensors
from halfquad_gym.params import get_profile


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
    rng = np.random.default_rng(1)
    w = np.zeros(200000)
    g = sensors.gyro(w, 0.01, 0.005, 8.0, rng)
    assert g.mean() == pytest.approx(0.01, abs=1e-4)
    assert g.std() == pytest.approx(0.005, rel=0.02)
    single = [sensors.gyro(0.0, 0.01, 0.005, 8.0, rng) for _ in range(20000)]
    assert np.std(single) == pytest.approx(0.005, rel=0.05)


def test_gyro_saturates_at_full_scale():
    rng = np.random.default_rng(0)
    fs = math.radians(500)
    assert sensors.gyro(20.0, 0.0, 0.0, fs, rng) == fs
    assert np.all(sensors.gyro(np.array([-20.0, 20.0]), 0.0, 0.01, fs, rng) == [-fs, fs])


def test_bias_draws_are_seeded():
    lab = get_profile("lab").nominal
    a = sensors.draw_gyro_bias(lab, np.random.default_rng(5))
    b = sensors.draw_gyro_bias(lab, np.random.default_rng(5))
    assert a == b != 0.0
    assert sensors.draw_gyro_bias(get_profile("ideal").nominal, np.random.default_rng(5)) == 0.0
