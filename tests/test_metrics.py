import math

import control
import numpy as np
import pytest

from halfquad_gym.metrics import LAB_SPECS, step_metrics


def second_order(zeta, wn, T=60.0, n=60001, gain=1.0):
    sys = control.tf([gain * wn**2], [1, 2 * zeta * wn, wn**2])
    t = np.linspace(0, T, n)
    return sys, t, control.step_response(sys, t).outputs


@pytest.mark.parametrize("zeta,wn", [(0.2, 2.0), (0.6364, 2.7), (0.45, 5.0)])
def test_against_analytic_second_order(zeta, wn):
    _, t, y = second_order(zeta, wn)
    m = step_metrics(t, y, 0.0, 1.0)
    wd = wn * math.sqrt(1 - zeta**2)
    assert m.peak_time_s == pytest.approx(math.pi / wd, abs=2e-3)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=1e-3)
    assert m.steady_state_error_deg == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(
    "num,den",
    [([4.0], [1, 1.2, 4.0]), ([2.0, 6.0], [1, 3, 6.0]), ([1.0], [1, 2, 1]), ([3.0], [1, 0.8, 2.0])],
)
def test_against_control_step_info(num, den):
    sys = control.tf(num, den)
    t = np.linspace(0, 30, 30001)
    y = control.step_response(sys, t).outputs
    m = step_metrics(t, y, 0.0, 1.0)
    ref = control.step_info(y, t, yfinal=math.radians(m.final_value_deg))
    assert m.peak_time_s == pytest.approx(ref["PeakTime"], abs=1e-9)
    assert m.overshoot_pct == pytest.approx(ref["Overshoot"], abs=1e-6)
    assert m.rise_time_s == pytest.approx(ref["RiseTime"], abs=1e-9)
    assert m.settling_time_s == pytest.approx(ref["SettlingTime"], abs=1e-9)
    sysref = control.step_info(sys, T=t)
    assert m.overshoot_pct == pytest.approx(sysref["Overshoot"], abs=1e-3)


def test_negative_and_offset_steps_mirror():
    _, t, y = second_order(0.5, 3.0)
    up = step_metrics(t, math.radians(-45) + math.radians(90) * y, math.radians(-45), math.radians(45))
    down = step_metrics(t, math.radians(45) - math.radians(90) * y, math.radians(45), math.radians(-45))
    for f in ("peak_time_s", "overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_deg"):
        assert getattr(up, f) == pytest.approx(getattr(down, f), abs=1e-9)


def test_hardware_run_semantics():
    """Guide Fig. 3.6: stops at 48.3 deg for a 45 deg setpoint, never exceeding it."""
    t = np.linspace(0, 10, 5001)
    final = math.radians(48.3)
    r0 = math.radians(-45)
    y = r0 + (final - r0) * np.clip(t / 1.9, 0, 1) ** 0.5
    m = step_metrics(t, y, r0, math.radians(45))
    assert m.overshoot_pct == pytest.approx(0.0, abs=1e-9)
    assert m.steady_state_error_deg == pytest.approx(3.3, abs=1e-9)
    assert m.peak_time_s == pytest.approx(1.9, abs=2e-3)
    assert not m.passed and m.checks == {"e_ss": False, "t_p": True, "PO": True, "voltage": True}


def test_guide_simulation_numbers():
    """Guide Fig. 3.3: peak 49.9 deg on a -45 -> 45 step is PO = 5.4 %."""
    t = np.linspace(0, 10, 10001)
    r0, r1 = math.radians(-45), math.radians(45)
    y = np.full_like(t, r1)
    y[t < 1.4] = r0 + (r1 - r0) * t[t < 1.4] / 1.4 * (49.9 + 45) / 90
    y[(t >= 1.4) & (t < 3)] = r1 + math.radians(4.9) * (1 - (t[(t >= 1.4) & (t < 3)] - 1.4) / 1.6)
    m = step_metrics(t, y, r0, r1)
    assert m.overshoot_pct == pytest.approx(4.9 / 90 * 100, abs=0.01)
    assert round(m.overshoot_pct, 1) == 5.4
    assert m.passed


def test_saturated_time_and_voltage_check():
    t = np.arange(0, 5, 0.01)
    y = 1 - np.exp(-3 * t)
    u = np.where(t < 0.3, 24.0, 3.0)
    m = step_metrics(t, y, 0.0, 1.0, u=u)
    assert m.saturated_time_s == pytest.approx(0.3, abs=1e-9)
    assert m.max_abs_voltage == 24.0 and m.checks["voltage"]
    m2 = step_metrics(t, y, 0.0, 1.0, u=np.where(t < 0.8, -24.0, 0.0))
    assert m2.saturated_time_s == pytest.approx(0.8, abs=1e-9) and not m2.checks["voltage"]
    assert LAB_SPECS.saturated_time_s == 0.5


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"t": [0, 1], "y": [0, 1]}, "at least 3"),
        ({"t": [0, 2, 1, 3], "y": [0, 1, 1, 1]}, "increasing"),
        ({"t": [0, 1, 2, 3], "y": [0, np.nan, 1, 1]}, "NaN"),
        ({"t": [0, 1, 2, 3], "y": [0, 1, 1]}, "same length"),
        ({"t": [0, 1, 2, 3], "y": [0, 1, 1, 1], "r1": 0.0}, "differ"),
    ],
)
def test_bad_input(kwargs, needle):
    args = {"r0": 0.0, "r1": 1.0, **kwargs}
    with pytest.raises(ValueError, match=needle):
        step_metrics(args.pop("t"), args.pop("y"), args.pop("r0"), args.pop("r1"), final_window=0.5)


def test_spec_text_shows_two_decimals_near_the_overshoot_limit():
    from halfquad_gym.metrics import spec_text

    assert spec_text("overshoot_pct", 7.46) == "7.46" and spec_text("overshoot_pct", 7.54) == "7.54"
    assert spec_text("overshoot_pct", 2.63) == "2.6" and spec_text("overshoot_pct", 0.0) == "0.0"
    assert spec_text("peak_time_s", 1.996) == "2.00" and spec_text("overshoot_pct", float("nan")) == "-"


def test_a_response_that_never_moves_has_no_overshoot_rise_or_settling():
    """PO, rise and settling are undefined for a yaw that stays put (as control.step_info leaves them):
    NaN, printed "-", and the PO spec fails rather than reading "PO inf"."""
    import math

    import numpy as np

    from halfquad_gym.metrics import step_metrics

    t = np.arange(0, 20.02, 0.02)
    m = step_metrics(t, np.zeros_like(t), 0.0, math.radians(45))
    assert math.isnan(m.overshoot_pct) and math.isnan(m.rise_time_s) and math.isnan(m.settling_time_s)
    assert not m.checks["PO"] and m.steady_state_error_deg == pytest.approx(45.0)


def test_tracking_metrics_of_a_constant_lag_and_of_the_voltage():
    """A yaw that trails a sine by exactly 1.5 deg: rms = max = 1.5 deg, IAE = 1.5 deg x the duration."""
    import math

    from halfquad_gym.metrics import tracking_metrics

    t = np.arange(1001) * 0.02
    r = np.radians(30.0) * np.sin(2 * np.pi * 0.05 * t)
    m = tracking_metrics(t, r - np.radians(1.5), r, u=np.where(t < 0.3, 24.0, 5.0))
    assert m.rms_error_deg == pytest.approx(1.5, rel=1e-12) and m.max_error_deg == pytest.approx(1.5, rel=1e-12)
    assert m.iae == pytest.approx(math.radians(1.5) * 1001 * 0.02, rel=1e-12)
    assert m.saturated_time_s == pytest.approx(0.3) and m.passed  # 1.5 <= 2 deg, 0.3 <= 0.5 s at 24 V
    worse = tracking_metrics(t, r - np.radians(2.5), r)
    assert not worse.passed and worse.checks == {"tracking": False, "voltage": True}
    with pytest.raises(ValueError, match="r must have the same length as t"):
        tracking_metrics(t, r, r[:-1])


def test_the_scorers_take_the_record_by_position_and_their_options_by_keyword():
    """Each scorer reads ``(t, y, setpoint, u)`` positionally and nothing further, so a float that
    meant one option (the voltage limit, the final window, a rejection test's bound) cannot land
    in another: the old positional forms fail loudly.  Given by name, an option means the same."""
    from halfquad_gym.metrics import rejection_metrics, tracking_metrics

    t = np.arange(0, 10, 0.02)
    y = np.where(t < 1.0, 0.0, 1.0)
    u = np.where(t < 0.4, 24.0, np.where(t < 0.6, 12.0, 0.0))
    with pytest.raises(TypeError, match="positional"):
        step_metrics(t, y, 0.0, 1.0, u, 12.0)  # type: ignore[misc]
    with pytest.raises(TypeError, match="positional"):
        tracking_metrics(t, y, y, u, 12.0)  # type: ignore[misc]
    with pytest.raises(TypeError, match="positional"):
        rejection_metrics(t, y, 0.0, 1.0, 5.0)  # type: ignore[misc]
    with pytest.raises(TypeError, match="recover_from"):
        rejection_metrics(t, y, 0.0, u, deviation_bound_deg=5.0)  # type: ignore[call-arg]
    # the default limit is the spec's 24 V (0.4 s at it); a plant clamped at 12 V saturates for 0.6 s
    assert LAB_SPECS.voltage_limit == 24.0
    assert step_metrics(t, y, 0.0, 1.0, u).saturated_time_s == pytest.approx(0.4)
    assert step_metrics(t, y, 0.0, 1.0, u, voltage_limit=12.0).saturated_time_s == pytest.approx(0.6)
    held = rejection_metrics(t, y, 1.0, u, recover_from=2.0, deviation_bound_deg=60.0, voltage_limit=12.0)
    assert held.saturated_time_s == pytest.approx(0.6) and held.recovery_time_s == 0.0
