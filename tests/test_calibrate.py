import pytest

from agents.commands.calibrate import calibrate, pd_lab_square
from halfquad_gym.params import get_profile


def test_pd_on_lab_reproduces_the_hardware_final_value():
    """Guide Fig. 3.6: settles 3.3 deg beyond the setpoint with no overshoot (PD fails e_ss)."""
    r = pd_lab_square(get_profile("lab").nominal)
    assert r["steady_state_error_deg"] == pytest.approx(3.3, abs=0.5)
    assert r["overshoot_pct"] <= 1.0
    assert not r["pass_e_ss"]


def test_calibration_refits_the_lab_friction():
    """The fit from its documented start lands on the hardware's final value with no overshoot."""
    p, rec = calibrate(mode="friction", maxiter=80)
    assert rec["steady_state_error_deg"] == pytest.approx(3.3, abs=0.5)
    assert rec["overshoot_pct"] <= 1.0
    lab = get_profile("lab").nominal
    assert p.coulomb_friction == pytest.approx(lab.coulomb_friction, rel=0.05)
    assert p.static_friction == pytest.approx(lab.static_friction, rel=0.05)
