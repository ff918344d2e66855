import control
import numpy as np
import pytest

from halfquad_gym import AeroParams, model


def test_transfer_function_is_guide_eq_2_4():
    p = AeroParams()
    G = model.transfer_function(p)
    num, den = G.num[0][0], G.den[0][0]
    assert np.allclose(num / den[0], [-2 * p.Kyp / p.Jy])
    assert np.allclose(den / den[0], [1, p.Dy / p.Jy, 0])
    # K / (s (tau s + 1)) form
    s = 1j * 2.3
    assert complex(G(s)) == pytest.approx(p.K / (s * (p.tau * s + 1)))


def test_state_space_matches_tf():
    p = AeroParams(Dy=0.03, Kyp=-0.002)
    S = model.state_space(p)
    assert np.allclose(S.A, [[0, 1], [0, -p.Dy / p.Jy]])
    assert np.allclose(S.B, [[0], [-2 * p.Kyp / p.Jy]])
    G = control.ss2tf(S)
    for w in (0.1, 1.0, 10.0):
        assert complex(G(1j * w)) == pytest.approx(complex(model.transfer_function(p)(1j * w)))


def test_lab_constants():
    assert model.steady_state_gain() == pytest.approx(0.0054 / 0.022)
    assert model.time_constant() == pytest.approx(0.0219921 / 0.022, rel=1e-5)


def test_rejects_non_params():
    with pytest.raises(TypeError):
        model.transfer_function({"Jy": 1})
