"""The hardware backend, tested through the simulated card (Quanser's SDK cannot be installed here).

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import csv
import json
import math
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.benchmark import run_episode, run_protocol
from halfquad_gym.hardware import (
    HIL_INSTALL,
    HalfQuadYawHardwareEnv,
    HardwareConfig,
    HardwarePlant,
    HardwareUnavailable,
    HomingError,
    SafetyTrip,
    SimulatedHIL,
)
from halfquad_gym.metrics import LAB_SPECS
from halfquad_gym.params import get_profile

ROOT = Path(__file__).resolve().parents[1]


def card(**kw):
    kw.setdefault("virtual_clock", True)
    return SimulatedHIL(**kw)


def assert_safe(rec):
    """0 V on both motors, amplifiers off, task gone, watchdog stopped, card closed."""
    assert rec["closed"]
    assert all(v == 0.0 for v in rec["analog"].values()) and set(rec["analog"]) == {"0", "1"}
    assert all(v == 0 for v in rec["digital"].values()) and set(rec["digital"]) == {"0", "1"}
    assert rec["motor_voltage"] == 0.0
    names = [e["event"] for e in rec["events"]]
    assert "task_delete" in names and names.index("task_delete") > names.index("task_start")
    assert names[-2:] == ["watchdog_stop", "close"]


class Raising:
    """A policy that fails after ``n`` calls."""

    def __init__(self, n):
        self.inner, self.n = make_baseline("lqi", 0.02), n

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.n -= 1
        if self.n < 0:
            raise RuntimeError("policy failure")
        return self.inner.predict(obs, state, episode_start, deterministic)


# -- configuration -----------------------------------------------------------------
def test_config_defaults_are_the_aero2_wiring():
    c = HardwareConfig()
    assert (c.card, c.board) == ("quanser_aero2_usb", "0")
    assert c.motor_channels == (0, 1) and c.motor_signs == (-1.0, 1.0) and c.enable_channels == (0, 1)
    assert (c.encoder_channel, c.counts_per_rev, c.encoder_sign) == (3, 4096, 1.0)
    assert c.gyro_channel == 3002 and c.voltage_limit == 24.0 and c.sample_rate == 500.0
    # the yaw rate from the encoder velocity, as Quanser's driver reads it, until the wiring check finds the gyro
    assert (c.rate_source, c.velocity_channel) == ("encoder_velocity", 14003)
    assert c.led_channels == (11000, 11001, 11002) and c.resolved_buffer_overflow == "error"
    assert c.watchdog_timeout <= 0.1 and c.max_rate_deg == 400.0


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("voltage_limit", 30.0, "(0, 24] V"),
        ("watchdog_timeout", 0.5, "(0, 0.1] s"),
        ("motor_signs", (1.0, 2.0), "+1.0 or -1.0"),
        ("enable_channels", (0, 0), "two different"),
        ("counts_per_rev", 0, "integer >= 4"),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value, allowed):
    with pytest.raises(ValueError, match=f"HardwareConfig.{field}=.*allowed: .*{re.escape(allowed)}"):
        HardwareConfig(**{field: value})


def test_dt_must_be_whole_card_samples():
    with pytest.raises(ValueError, match="whole number of card samples"):
        HardwarePlant(0.015, card=card())


def test_missing_quanser_package_gives_the_install_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "quanser", None)  # makes `import quanser...` raise ImportError
    monkeypatch.setitem(sys.modules, "quanser.hardware", None)
    with pytest.raises(HardwareUnavailable, match="Quanser SDK"):
        HardwarePlant(0.02)
    assert "pip" in HIL_INSTALL and "--simulated-card" in HIL_INSTALL


def test_cli_without_the_sdk_prints_the_install_message_not_a_traceback(tmp_path):
    code = (
        "import sys; sys.modules['quanser'] = None; from agents.cli import main; raise SystemExit(main(sys.argv[1:]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, "run", "--policy", "lqi", "--hardware", "--csv", str(tmp_path / "r.csv")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert "Quanser SDK" in out.stderr and "Traceback" not in out.stderr


# -- the loop ----------------------------------------------------------------------
def test_plant_reads_encoder_and_gyro_in_si_units():
    c = card(profile="ideal", velocity_window=None)  # the true rate, so the units are checked exactly
    with HardwarePlant(0.02, card=c) as p:
        p.reset(0.0)
        for _ in range(50):
            p.apply(6.0)
        yaw, rate = p.measure()
        true = c._plant.state
        assert abs(yaw - true.psi) <= math.pi / 4096 + 1e-12  # within half an encoder count
        assert rate == pytest.approx(true.omega, abs=1e-12)  # the card's true rate, in counts/s
        assert rate > 0.5  # positive voltage turns the Aero's yaw positive
    c = card(profile="ideal")
    with HardwarePlant(0.02, config=replace(HardwareConfig(), rate_source="gyro"), card=c) as p:
        p.reset(0.0)
        for _ in range(50):
            p.apply(6.0)
        assert p.measure()[1] == pytest.approx(c._plant.state.omega, abs=1e-12)  # ideal gyro: no bias, no noise


def test_run_csv_equals_the_voltages_the_card_was_sent(tmp_path):
    from agents.cli import main

    csv_path, log = tmp_path / "run.csv", tmp_path / "card.json"
    args = ["run", "--policy", "lqi", "--hardware", "--simulated-card", "--virtual-clock", "--csv", str(csv_path)]
    assert main([*args, "--card-log", str(log), "--json", str(tmp_path / "s.json")]) == 0
    rows = list(csv.DictReader(open(csv_path)))
    assert list(rows[0]) == ["t", "voltage", "yaw", "gyro", "reference"] and len(rows) == 1001
    v = np.array([float(r["voltage"]) for r in rows])[:-1]
    rec = json.load(open(log))
    assert_safe(rec)
    # every analog write is (-u, +u); the episode's 1000 writes are the CSV's voltages, in order
    sent = [0.5 * (w["values"][1] - w["values"][0]) for w in rec["writes"]["analog"]]
    starts = [i for i in range(len(sent) - v.size + 1) if sent[i] == v[0] and sent[i : i + v.size] == v.tolist()]
    assert len(starts) == 1
    # and the motors saw each of them for exactly one period (10 samples at 500 Hz)
    seen = np.array(rec["samples"]["voltage"])
    held = np.repeat(v, 10)
    hits = [
        i
        for i in range(seen.size - held.size + 1)
        if seen[i] == held[0] and np.array_equal(seen[i : i + held.size], held)
    ]
    assert len(hits) == 1
    wd = rec["watchdog"]
    assert wd["timeout"] <= 0.1 and wd["reloads"] >= 10000 and wd["max_reload_gap"] <= 0.1 and not wd["expired"]


def test_virtual_clock_run_matches_eval_on_the_same_plant(tmp_path):
    """``halfquad run --hardware --simulated-card --virtual-clock`` against ``halfquad eval`` on ``lab``.

    PO and saturated time agree within 1 % of the spec's bound.  t_p is read off the
    encoder on the device, whose count at the peak holds for a few samples while the
    true yaw creeps through its last fraction of a count, so it agrees within 3 samples
    (0.06 s).  The card's sensor noise is its own, not the episode's of ``eval``, and
    e_ss and IAE depend on it: they must lie within what ``eval`` gives over eight
    seeds, widened by one encoder count (the device reads e_ss off the encoder) and by
    1 % of the IAE.  Both only from above: the card's rate is its encoder's count
    difference, quiet at rest where the simulator's gyro is noisy, so the device may do
    better than every seed of ``eval``.
    """
    from agents.cli import main

    assert (
        main(
            [
                "run",
                "--policy",
                "lqi",
                "--hardware",
                "--simulated-card",
                "--virtual-clock",
                "--csv",
                str(tmp_path / "r.csv"),
                "--json",
                str(tmp_path / "hw.json"),
            ]
        )
        == 0
    )
    assert main(["eval", "--policy", "lqi", "--profile", "lab", "--json", str(tmp_path / "sim.json")]) == 0
    hw = json.load(open(tmp_path / "hw.json"))["records"]
    sim = next(r for r in json.load(open(tmp_path / "sim.json"))["records"] if r["test"] == "lab_square")
    assert len(hw) == 1 and hw[0]["step_time_s"] == sim["step_time_s"] == 10.0
    h = hw[0]
    assert abs(h["overshoot_pct"] - sim["overshoot_pct"]) <= 0.01 * LAB_SPECS.overshoot_pct
    assert abs(h["saturated_time_s"] - sim["saturated_time_s"]) <= 0.01 * LAB_SPECS.saturated_time_s
    assert abs(h["peak_time_s"] - sim["peak_time_s"]) <= 3 * 0.02 + 1e-9
    seeds = [run_protocol(make_baseline("lqi"), "lab", seed=s, record=False).records[0] for s in range(8)]
    count = math.degrees(get_profile("lab").nominal.encoder_resolution)
    ess = [r["steady_state_error_deg"] for r in seeds]
    assert h["steady_state_error_deg"] <= max(ess) + count
    iae = [r["iae"] for r in seeds]
    assert h["iae"] <= 1.01 * max(iae)
    assert h["passed"] == sim["passed"]


def test_eval_with_the_cards_rate_sensor_reproduces_the_card_run_on_both_sides(tmp_path, capsys):
    """``eval`` on ``lab`` whose rate is the card's encoder velocity (``velocity_window`` 20 ms, the
    simulated card's count difference) against the virtual-clock run on that card: the sim-to-real gap
    in the rate sensor closed, so e_ss agrees within one encoder count and the IAE within 1 %, both
    ways; PO and the time at the limit within 1 % of their bounds, t_p within 3 samples."""
    from agents.cli import main
    from halfquad_gym.hardware.simulated import VELOCITY_WINDOW

    prof = tmp_path / "lab_counts.json"
    replace(get_profile("lab").nominal, velocity_window=VELOCITY_WINDOW).save(prof)
    assert main(["run", "--policy", "lqi", "--hardware", "--simulated-card", "--virtual-clock",
                 "--csv", str(tmp_path / "r.csv"), "--json", str(tmp_path / "hw.json")]) == 0  # fmt: skip
    # the run on `lab` says that its rate sensor is not the card's, and the run on the profile that has it does not
    assert "note: the profile 'lab' models the yaw rate as a gyro's, and this device reads its encoder velocity" in (
        capsys.readouterr().err
    )
    assert main(["run", "--policy", "lqi", "--profile", str(prof), "--hardware", "--simulated-card",
                 "--virtual-clock", "--csv", str(tmp_path / "r2.csv")]) == 0  # fmt: skip
    assert "models the yaw rate" not in capsys.readouterr().err
    assert main(["eval", "--policy", "lqi", "--profile", str(prof), "--json", str(tmp_path / "sim.json")]) == 0
    (h,) = json.load(open(tmp_path / "hw.json"))["records"]
    sim = next(r for r in json.load(open(tmp_path / "sim.json"))["records"] if r["test"] == "lab_square")
    count = math.degrees(get_profile("lab").nominal.encoder_resolution)
    assert abs(h["steady_state_error_deg"] - sim["steady_state_error_deg"]) <= count + 1e-9
    assert h["iae"] == pytest.approx(sim["iae"], rel=0.01)
    assert abs(h["overshoot_pct"] - sim["overshoot_pct"]) <= 0.01 * LAB_SPECS.overshoot_pct
    assert abs(h["saturated_time_s"] - sim["saturated_time_s"]) <= 0.01 * LAB_SPECS.saturated_time_s
    assert abs(h["peak_time_s"] - sim["peak_time_s"]) <= 3 * 0.02 + 1e-9
    assert h["passed"] == sim["passed"]


def test_hardware_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("HalfQuadYawHardware-v1", card=card(), reference="lab_square", episode_seconds=2.0)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_hardware_env_info_and_reset_homes_to_the_initial_yaw():
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c, reference="lab_square", episode_seconds=1.0)
    obs, info = env.reset(seed=0)
    assert abs(info["yaw"] - math.radians(-45)) <= math.radians(2.0)  # homed from 0 deg, at rest
    assert abs(info["yaw_rate"]) < math.radians(2.0) and info["yaw"] == info["measured_yaw"]
    assert {"missed_deadlines", "lateness_s"} <= set(info)
    for _ in range(50):
        obs, r, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
    assert trunc and c._motor_voltage() == 0.0  # 0 V at truncation
    env.close()
    assert_safe(c.record())


def test_homing_that_cannot_settle_raises_and_leaves_zero_volts():
    c = card()
    cfg = replace(HardwareConfig(), homing_timeout=0.3)
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, reference="lab_square")
    with pytest.raises(HomingError, match="homing to -45.0 deg did not settle"):
        env.reset(seed=0)
    assert c._motor_voltage() == 0.0
    env.close()
    assert_safe(c.record())


def test_default_homing_meets_the_tolerance_where_the_lqi_baseline_stalls():
    """Why the built-in homing is its own servo and not the LQI baseline: on ``lab`` the
    LQI (tuned for e_ss <= 2 deg, integral within 0.9 deg only) stops about 1 deg short
    of a target 30 deg away, outside the 0.5 deg homing tolerance, while the servo gets
    there.  The LQI can still home through ``homing=``, where a looser tolerance suits."""
    target = math.radians(30.0)
    cfg = replace(HardwareConfig(), homing_timeout=8.0)
    env = HalfQuadYawHardwareEnv(card=card(), config=cfg, reference="lab_square")
    try:
        env.reset(seed=0, options={"initial_yaw": target})
        yaw = env.plant.measure()[0]
        assert abs(yaw - target) <= math.radians(cfg.homing_tolerance_deg)
    finally:
        env.close()
    lqi = make_baseline("lqi", params=get_profile("lab").nominal)
    env = HalfQuadYawHardwareEnv(card=card(), config=cfg, reference="lab_square", homing=lqi)
    try:
        with pytest.raises(HomingError, match="homing to 30.0 deg did not settle") as err:
            env.reset(seed=0, options={"initial_yaw": target})
        stalled = float(re.search(r"\(yaw (-?[\d.]+) deg\)", str(err.value)).group(1))
        assert 0.5 < 30.0 - stalled < 2.0  # short of the target, within the step spec
    finally:
        env.close()
    loose = replace(cfg, homing_tolerance_deg=2.0)
    env = HalfQuadYawHardwareEnv(card=card(), config=loose, reference="lab_square", homing=lqi)
    try:
        env.reset(seed=0, options={"initial_yaw": target})  # homes within 2 deg
    finally:
        env.close()


def test_reader_task_at_the_control_rate():
    """``sample_rate = 1/dt`` runs the reader task at the control rate: one sample a
    period, and the checks and the watchdog reload once a period (default: 500 Hz,
    ``dt * 500`` samples a period)."""
    cfg = replace(HardwareConfig(), sample_rate=50.0)
    c = card(wiring=cfg)
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, dt=0.02, reference="lab_square", episode_seconds=4.0)
    lqi = make_baseline("lqi", params=get_profile("lab").nominal)
    seen: list[tuple[int, int]] = []
    try:
        run_episode(lqi, env, on_step=lambda k, obs, info: seen.append((k, info.get("missed_deadlines", 0))))
    finally:
        env.close()
    assert seen[-1] == (200, 0)  # 4 s at 50 Hz, no deadline missed
    rec = c.record()
    assert_safe(rec)
    starts = [e for e in rec["events"] if e["event"] == "task_start"]
    assert starts and all(e["frequency"] == 50.0 for e in starts)
    # one sample per period: the card sampled every 0.02 s
    t = np.array(rec["samples"]["t"])
    assert np.allclose(np.diff(t), 0.02)
    wd = rec["watchdog"]
    assert wd["max_reload_gap"] <= 0.1 and not wd["expired"]


# -- exit paths ----------------------------------------------------------------------
def test_exception_in_the_policy_leaves_the_outputs_safe():
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c, reference="lab_square")
    with pytest.raises(RuntimeError, match="policy failure"):
        try:
            run_episode(Raising(100), env)
        finally:
            env.close()
    assert_safe(c.record())


SCRIPT = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (pytest may run us with SIGINT ignored)
from agents.cli import main
raise SystemExit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_stop_the_device_run_safely(tmp_path, sig, code):
    log, out_csv = tmp_path / "card.json", tmp_path / "run.csv"
    args = [
        "run",
        "--policy",
        "lqi",
        "--hardware",
        "--simulated-card",
        "--seconds",
        "30",
        "--csv",
        str(out_csv),
        "--card-log",
        str(log),
    ]
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("running lqi on the simulated card"), line + proc.stderr.read()
        line = proc.stdout.readline()  # after the homing, in real time
        assert "episode started" in line, line
        time.sleep(0.5)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err, err
    rec = json.load(open(log))
    assert_safe(rec)
    assert rec["watchdog"]["reloads"] > 100 and not rec["watchdog"]["expired"]
    assert sum(1 for _ in open(out_csv)) > 2  # the partial run is on disk


def test_uncaught_exception_without_close_is_made_safe_at_exit(tmp_path):
    log = tmp_path / "card.json"
    code = f"""
import gymnasium as gym, numpy as np, halfquad_gym
from halfquad_gym.hardware import SimulatedHIL
env = gym.make("HalfQuadYawHardware-v1", card=SimulatedHIL(virtual_clock=True, card_log={str(log)!r}))
env.reset(seed=0)
env.step(np.ones(1, dtype=np.float32))
raise RuntimeError("user code failed mid-episode")
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "user code failed" in out.stderr
    assert_safe(json.load(open(log)))


def test_expired_watchdog_zeroes_the_outputs():
    c = card()
    p = HardwarePlant(0.02, card=c)
    p.reset(0.0)
    for _ in range(5):
        p.apply(12.0)
    assert c._motor_voltage() == 12.0
    last = c.watchdog["last_reload"]
    c.advance(0.5)  # the host hangs: nobody reloads the watchdog
    assert c.watchdog_is_expired()
    assert c.watchdog["expired_at"] == pytest.approx(last + HardwareConfig().watchdog_timeout)
    assert set(c.analog.values()) == {0.0} and set(c.digital.values()) == {0} and c._motor_voltage() == 0.0
    i = next(k for k, t in enumerate(c.samples["t"]) if t > c.watchdog["expired_at"] + 1e-9)
    assert c.samples["voltage"][i] == 0.0 and c.samples["voltage"][i - 10] == 12.0
    p.close()
    assert_safe(c.record())


def test_watchdog_expires_in_real_time_too():
    c = card(virtual_clock=False)
    p = HardwarePlant(0.02, card=c)
    p.apply(6.0)
    time.sleep(0.25)
    assert c.watchdog_is_expired() and c._motor_voltage() == 0.0
    p.close()
    assert_safe(c.record())


# -- safety trips ----------------------------------------------------------------------
def test_rate_trip(tmp_path):
    c = card(profile="ideal")
    cfg = replace(HardwareConfig(), max_rate_deg=100.0, trip_log=str(tmp_path / "trip.csv"))
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, reference="step")
    env.reset(seed=0)
    with pytest.raises(SafetyTrip, match=r"yaw rate reached 10\d deg/s .*limit max_rate_deg=100"):
        for _ in range(1000):
            env.step(np.ones(1, dtype=np.float32))
    assert c._motor_voltage() == 0.0
    rows = list(csv.DictReader(open(tmp_path / "trip.csv")))
    assert len(rows) > 100 and abs(float(rows[-1]["gyro"])) > math.radians(100)
    with pytest.raises(SafetyTrip, match="call reset"):
        env.step(np.zeros(1, dtype=np.float32))
    env.close()
    assert_safe(c.record())


def test_encoder_gyro_disagreement_trip(tmp_path):
    c = card()
    # the gyro as the rate source, with the wrong sign: a wiring error
    cfg = replace(HardwareConfig(), rate_source="gyro", gyro_sign=-1.0, trip_log=str(tmp_path / "trip.csv"))
    p = HardwarePlant(0.02, config=cfg, card=c)
    with pytest.raises(SafetyTrip, match="encoder .* and the gyro rate .* disagreed"):
        for _ in range(200):
            p.apply(10.0)
    assert c._motor_voltage() == 0.0 and (tmp_path / "trip.csv").exists()
    p.close()
    assert_safe(c.record())


class Slow:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        time.sleep(0.015)  # longer than half of dt = 0.02 s
        return np.zeros((1, 1), dtype=np.float32), state


def test_late_periods_trip(tmp_path):
    c = card(virtual_clock=False, profile="ideal")
    cfg = replace(HardwareConfig(), trip_log=str(tmp_path / "trip.csv"))
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, reference="step", episode_seconds=5.0)
    with pytest.raises(SafetyTrip, match="periods were late"):
        run_episode(Slow(), env)
    assert env.unwrapped.hardware.missed_deadlines > 5
    env.close()
    assert_safe(c.record())


# -- identify -> design -> run ----------------------------------------------------------
def another_aero(Jy=0.9, Dy=1.1, Kyp=1.15, friction=1.2, thrust_lag=0.02):
    """A simulated Aero that is no profile: ``lab`` with other inertia, damping, thrust (factors), friction
    (a factor on both) and rotor lag (s)."""
    lab = get_profile("lab").nominal
    fc, fs = lab.coulomb_friction * friction, lab.static_friction * friction
    return replace(lab, Jy=lab.Jy * Jy, Dy=lab.Dy * Dy, Kyp=lab.Kyp * Kyp, thrust_lag=thrust_lag,
                   coulomb_friction=fc, static_friction=fs)  # fmt: skip


def test_identify_design_run_loop_meets_the_specs_on_another_plant(tmp_path, capsys):
    """The documented loop (docs/hardware.md) on a simulated Aero that differs from ``lab`` in inertia, damping,
    thrust, friction and rotor lag: identify it, design LQI on the result, run it there."""
    from agents.cli import main

    aero = another_aero()
    aero.save(tmp_path / "aero.json")
    card_args = ["--hardware", "--simulated-card", "--virtual-clock", "--card-profile", str(tmp_path / "aero.json")]
    prof = str(tmp_path / "p.json")
    assert (
        main(
            [
                "identify",
                "--experiment",
                "all",
                *card_args,
                "--save-profile",
                prof,
                "--traces-out",
                str(tmp_path / "traces"),
            ]
        )
        == 0
    )
    p = halfquad_gym.AeroParams.load(prof)
    # what the design uses, Dy/Jy and Kyp/Jy, is identified within 5 % (Jy itself is kept from lab)
    assert p.Dy / p.Jy == pytest.approx(aero.Dy / aero.Jy, rel=0.05)
    assert p.Kyp / p.Jy == pytest.approx(aero.Kyp / aero.Jy, rel=0.05)
    assert p.thrust_lag == pytest.approx(aero.thrust_lag, rel=0.15)
    src = json.load(open(prof))["fields"]
    assert src["Dy"]["source"].startswith("identified") and src["Jy"]["source"].startswith("kept from 'lab'")
    assert sorted(f.name for f in (tmp_path / "traces").iterdir())[:2] == ["free-decay.csv", "friction_down.csv"]
    assert main(["design", "lqi", "--profile", prof]) == 0
    assert (
        main(
            [
                "run",
                "--policy",
                "lqi",
                "--profile",
                prof,
                *card_args,
                "--csv",
                str(tmp_path / "run.csv"),
                "--json",
                str(tmp_path / "run.json"),
                "--plot",
                str(tmp_path / "run.png"),
            ]
        )
        == 0
    )
    (rec,) = json.load(open(tmp_path / "run.json"))["records"]
    assert rec["passed"], rec
    assert (tmp_path / "run.png").stat().st_size > 10000


def test_identify_train_run_loop_the_agent_meets_the_specs_on_another_plant(tmp_path, capsys):
    """The learned way back to the device, on a simulated card whose Aero is no profile (Jy x0.95,
    Dy x1.2, Kyp x1.1, friction x0.8, a 0.03 s lag): identify it with bootstrap intervals, train an
    agent (PPO, 200 000 steps: CI-sized) on the identified profile, which draws each identified
    field within its interval, and play its best model on the card; LQI designed on the same
    profile runs beside it.  The best model is picked on the identified profile, never on the
    card.  With this recipe the best model passed on the card for each of 10 seeds (see the
    docs' "Record, identify, train, run back", docs/hardware.md), so one seed here fails only when the loop does."""
    from agents.cli import main

    aero = another_aero(Jy=0.95, Dy=1.2, Kyp=1.1, friction=0.8, thrust_lag=0.03)
    aero.save(tmp_path / "aero.json")
    card_args = ["--hardware", "--simulated-card", "--virtual-clock", "--card-profile", str(tmp_path / "aero.json")]
    prof = tmp_path / "my_aero.json"
    # the guide's programs (this card is an Aero 1 and takes them): the profile the recipe's 10 seeds were measured on
    assert main(["identify", "--experiment", "all", *card_args, "--programs", "guide", "--bootstrap", "30",
                 "--save-profile", str(prof)]) == 0  # fmt: skip
    fields = json.loads(prof.read_text())["fields"]
    lab = get_profile("lab").nominal
    for name in ("Dy", "Kyp", "thrust_lag", "static_friction"):  # the card's plant, in the profile's units (lab's Jy)
        true = getattr(aero, name) * (1.0 if name == "thrust_lag" else lab.Jy / aero.Jy)
        lo, hi = fields[name]["interval"]
        assert lo <= true <= hi or true == pytest.approx(fields[name]["value"], rel=1e-6), (name, lo, hi, true)
    assert get_profile(str(prof)).randomized
    runs = tmp_path / "runs"
    # the recipe of those 10 seeds: the task's reward, unaveraged weights.  Training's default hold term
    # needs more than this CI-sized budget (PPO's first 7/7 on lab came at 217 000 to 240 000 steps with it)
    assert main(["train", "--learners", "1",
                 "--algo", "ppo", "--profile", str(prof), "--timesteps", "200000", "--eval-freq", "20000",
                 "--reward-weights", "{}", "--average-steps", "0", "--action-history", "0", "--out", str(runs),
                 "--no-progress"]) == 0  # fmt: skip
    assert "every episode draws a plant within the intervals of" in capsys.readouterr().err
    (run_dir,) = runs.iterdir()
    scores = {}
    for policy in (str(run_dir / "best_model.zip"), "lqi"):
        out = tmp_path / f"{Path(policy).stem}.json"
        assert main(["run", "--policy", policy, "--profile", str(prof), *card_args, "--csv", str(out) + ".csv",
                     "--json", str(out)]) == 0  # fmt: skip
        (scores[policy],) = json.loads(out.read_text())["records"]
    agent, lqi = scores.values()
    print({k: {m: r[m] for m in ("peak_time_s", "overshoot_pct", "steady_state_error_deg", "saturated_time_s")}
           for k, r in scores.items()})  # fmt: skip
    # halfquad run scores the lab_square step at 10 s.  On this card the 0.5 s saturation budget is
    # marginal for every design (LQI sits at 0.50 s), and the agent's time at the limit moved by one
    # control period between CPUs (0.48 s on the recording one, 0.52 s on another): so the agent must
    # pass e_ss, PO and t_p, stay within the voltage limit, and spend no more than one period longer at
    # the limit than LQI
    assert all(agent[f"pass_{k}"] for k in ("e_ss", "t_p", "PO")) and agent["max_abs_voltage"] <= 24.0 + 1e-9, agent
    assert agent["saturated_time_s"] <= lqi["saturated_time_s"] + 0.02 + 1e-9, (agent, lqi)
    assert lqi["passed"], lqi


def test_run_without_hardware_is_the_simulator_and_compare_sim_overlays(tmp_path, capsys):
    from agents.cli import main

    assert (
        main(
            [
                "run",
                "--policy",
                "pd",
                "--profile",
                "ideal",
                "--csv",
                str(tmp_path / "r.csv"),
                "--plot",
                str(tmp_path / "r.png"),
                "--compare-sim",
                "lab",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "### pd on `ideal`" in out and "### pd (simulator) on `lab`" in out
    card_ = run_protocol(make_baseline("pd", 0.02), profile="ideal")
    sq = next(r for r in card_.records if r["test"] == "lab_square")
    assert f"| step@10s | {sq['peak_time_s']:.2f} |" in out  # same step, same metrics as the protocol


@pytest.mark.parametrize("flag", ["--simulated-card", "--virtual-clock"])
def test_card_flags_need_hardware(flag, capsys):
    from agents.cli import main

    assert main(["run", "--policy", "lqi", flag]) == 2
    assert f"{flag} only makes sense with --hardware" in capsys.readouterr().err
    assert main(["run", "--policy", "lqi", "--simulated-card", "--virtual-clock"]) == 2
    assert "--virtual-clock, --simulated-card only make sense with --hardware" in capsys.readouterr().err


def test_the_benchmark_protocol_runs_on_the_hardware_env():
    """``run_protocol(policy, env=...)``: the seven tests one by one on the device, each homed to its start."""
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c)
    try:
        score = run_protocol(make_baseline("lqi", 0.02), env=env, name="lqi")
    finally:
        env.close()
    assert [r["test"] for r in score.records][:2] == ["lab_square", "step_+10"] and len(score.records) == 7
    assert score.profile == "simulated-card" and score.n_passed == 7
    assert_safe(c.record())


# -- issue 19: the defects found through Quanser's own wrapper ----------------------------
def test_reset_after_a_watchdog_expiry_re_arms_instead_of_crashing(tmp_path):
    """The host stalls mid-episode: the watchdog expires, the next period stops with
    WatchdogExpired (naming the card's own message), and ``reset`` clears the expiry
    before its first write, so the plant runs again."""
    from halfquad_gym.hardware import WatchdogExpired

    c = card()
    p = HardwarePlant(0.02, config=replace(HardwareConfig(), trip_log=str(tmp_path / "trip.csv")), card=c)
    p.reset(0.0)
    for _ in range(5):
        p.apply(6.0)
    c.advance(0.5)  # a host stall longer than the 0.1 s timeout
    assert c.watchdog_is_expired() and c._motor_voltage() == 0.0
    assert c.other == {11000: 0.0, 11001: 0.0, 11002: 1.0}  # the LED's expiration state: blue
    with pytest.raises(WatchdogExpired, match=r"watchdog expired \(SimulatedHILError -431: the watchdog has expired"):
        p.apply(6.0)
    p.reset(0.0)  # crashed with HILError -431 before: _arm wrote before clearing
    names = [e["event"] for e in c.events]
    expiry = names.index("watchdog_expired")
    cleared = names.index("watchdog_clear", expiry)
    refused = [i for i, e in enumerate(c.events) if e["event"] == "write_refused" and i > cleared]
    assert not refused and names.index("watchdog_start", cleared) > cleared
    for _ in range(10):
        assert p.apply(6.0) == 6.0
    assert c._motor_voltage() == 6.0 and not c.watchdog_is_expired()
    p.close()
    assert_safe(c.record())


def test_a_host_stall_between_episodes_is_harmless():
    """Between episodes the card is parked (0 V, amplifiers off, LED red, watchdog
    stopped): a stall there expires nothing, and the next reset re-arms cleanly."""
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c, reference="lab_square", episode_seconds=1.0)
    lqi = make_baseline("lqi", params=get_profile("lab").nominal)
    try:
        for episode in range(2):
            run_episode(lqi, env, seed=episode)
            assert not env.unwrapped.hardware.armed and c._motor_voltage() == 0.0
            assert c.digital == {0: 0, 1: 0} and c.other[11000] == 1.0  # amplifiers off, LED red
            c.advance(2.0)  # the host writes a CSV, trains, waits for the user...
            assert not c.watchdog_is_expired()
    finally:
        env.close()
    assert not any(e["event"] == "watchdog_expired" for e in c.events)
    assert_safe(c.record())


def test_identify_survives_a_slow_csv_write_between_experiments(tmp_path, monkeypatch):
    """``identify --experiment all --hardware`` crashed when writing a recording took
    longer than the watchdog's timeout; the card is now parked while the host writes."""
    from agents.cli import main
    from agents.commands import identify as identify_command
    from halfquad_gym import identify as ident

    c = card()
    monkeypatch.setattr(identify_command, "make_card", lambda args, cfg: c)
    stalls = []
    save = ident.save_csv

    def slow_save(trace, path):
        c.advance(0.5)  # a loaded machine: 437 ms for one CSV was seen
        stalls.append(path)
        save(trace, path)

    monkeypatch.setattr(ident, "save_csv", slow_save)
    args = ["identify", "--experiment", "all", "--hardware", "--simulated-card", "--virtual-clock"]
    assert main([*args, "--traces-out", str(tmp_path / "traces")]) == 0
    assert len(stalls) == 7  # the probe, free-decay, three steps, friction up and down
    assert not any(e["event"] == "watchdog_expired" for e in c.events)
    assert_safe(c.record())


class _Stalling(SimulatedHIL):
    """A card whose host stalls for ``stall`` s after ``after`` sample reads (a virtual clock)."""

    def __init__(self, after, stall, **kw):
        super().__init__(virtual_clock=True, **kw)
        self.after, self.stall = after, stall

    def task_read(self, *a):
        self.after -= 1
        if self.after == 0:
            self.advance(self.stall)
        return super().task_read(*a)


@pytest.mark.parametrize("command", ["run", "identify"])
def test_device_errors_are_reported_with_quanser_message(command, tmp_path, monkeypatch, capsys):
    """A host stall longer than the reader's 1 s buffer: the card's overflow error reaches
    the user as Quanser prints it, the message with the code, not a bare '-111'."""
    from agents.cli import main
    from agents.commands import identify as identify_command
    from agents.commands import run as run_command

    c = _Stalling(after=3000, stall=1.5)
    monkeypatch.setattr(run_command if command == "run" else identify_command, "make_card", lambda args, cfg: c)
    if command == "run":
        args = ["run", "--policy", "lqi", "--csv", str(tmp_path / "r.csv")]
    else:
        args = ["identify", "--experiment", "step"]
    assert main([*args, "--hardware", "--simulated-card", "--virtual-clock"]) == 3
    err = capsys.readouterr().err
    assert "stopped by SimulatedHILError -111: the reader's buffer of 500 samples overflowed" in err, err
    assert "outputs at 0 V, amplifiers off" in err
    assert_safe(c.record())


def test_simulated_hil_error_behaves_like_quanser_hil_error():
    from halfquad_gym.hardware import SimulatedHILError, card_error_text

    c = card()
    c.close()
    with pytest.raises(SimulatedHILError) as err:
        c.watchdog_reload()
    assert str(err.value) == "-13" and err.value.error_code == -13  # as HILError: str() is only the code
    assert err.value.get_error_message() == "the card is closed"
    assert card_error_text(err.value) == "SimulatedHILError -13: the card is closed"
    assert card_error_text(ValueError("x")) == "ValueError: x"


def test_closing_on_a_dead_card_warns_with_the_card_messages():
    c = card()
    p = HardwarePlant(0.02, card=c)
    c.close()  # the USB cable pulled
    with pytest.warns(RuntimeWarning, match=r"closing the Aero: stop task: SimulatedHILError -13: the card is closed"):
        p.close()


@pytest.mark.parametrize("command", ["run", "identify"])
def test_sdk_without_its_c_runtime_gives_the_instructions_and_exit_2(command, tmp_path):
    from tests.quanser_stub import write_package_without_runtime

    stub = write_package_without_runtime(tmp_path / "site")
    if command == "run":
        args = ["run", "--policy", "lqi", "--hardware", "--csv", str(tmp_path / "r.csv")]
    else:
        args = ["identify", "--experiment", "step", "--hardware"]
    env = {**__import__("os").environ, "PYTHONPATH": f"{stub}{__import__('os').pathsep}{ROOT}"}
    out = subprocess.run(
        [sys.executable, "-m", "agents.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 2, out.stderr
    assert "C libraries could not be loaded" in out.stderr and "quanser_runtime" in out.stderr
    assert "Quanser SDK" in out.stderr and "Traceback" not in out.stderr and "stopped by" not in out.stderr


# -- issue 19: Quanser's calling conventions and start/stop sequence --------------------------
def test_simulated_card_enforces_the_wrappers_buffer_types():
    c = card()
    chs = np.array([0, 1], dtype=np.uint32)
    with pytest.raises(TypeError, match="numpy dtype uint32"):
        c.write_analog([0, 1], 2, np.zeros(2))  # a list: ffi.from_buffer refuses it
    with pytest.raises(TypeError, match="uint32.*got int64"):
        c.write_analog(np.array([0, 1]), 2, np.zeros(2))
    with pytest.raises(TypeError, match="float64"):
        c.write_analog(chs, 2, np.zeros(2, dtype=np.float32))
    with pytest.raises(TypeError, match="int8"):
        c.write_digital(chs, 2, np.zeros(2))  # digital buffers are t_boolean (int8)
    with pytest.raises(TypeError, match="int32"):
        c.watchdog_set_digital_expiration_state(chs, 2, np.zeros(2, dtype=np.int8))  # DigitalState is an int32 enum
    from halfquad_gym.hardware import SimulatedHILError

    with pytest.raises(SimulatedHILError, match="^-1055$"):
        c.write_digital(chs, 2, np.ones(2, dtype=np.int8))  # enabling before set_digital_directions
    with pytest.raises(SimulatedHILError):
        c.write_analog(np.array([5], dtype=np.uint32), 1, np.zeros(1))  # not an Aero channel


def test_plant_follows_quanser_start_and_stop_sequence():
    """Against the card's recorded events: QUARC's start (clear the watchdog, output
    range, directions before any enable, 4x quadrature, LED), the reader's overflow mode
    set explicitly (an error on a device), the LED green while running and red after,
    blue as its expiration state, and Quanser's stop order."""
    c = card()
    with HardwarePlant(0.02, card=c) as p:
        p.reset(0.0)
        p.apply(3.0)
        assert c.other == {11000: 0.0, 11001: 1.0, 11002: 0.0}  # green while running
        n = c.task_read(c._task, 2, None, np.zeros(2, dtype=np.int32), None, np.zeros(2, dtype=np.float64))
        assert n == 2  # task_read returns the number of samples read
    ev = c.events
    names = [e["event"] for e in ev]
    assert names[:3] == ["open", "watchdog_clear", "set_analog_output_ranges"]
    assert ev[2]["ranges"] == [(-24.0, 24.0), (-24.0, 24.0)]
    enable = next(i for i, e in enumerate(ev) if e["event"] == "write_digital" and e["values"] == [1, 1])
    assert names.index("set_digital_directions") < enable
    assert next(e for e in ev if e["event"] == "set_encoder_quadrature_mode")["modes"] == [4]
    other_exp = next(e for e in ev if e["event"] == "watchdog_set_other_expiration_state")
    assert other_exp["values"] == {11000: 0.0, 11001: 0.0, 11002: 1.0}  # blue on expiry
    starts = [e for e in ev if e["event"] == "task_start"]
    assert starts and all(e["mode"] == "error" for e in starts)
    assert names.index("task_set_buffer_overflow_mode") < names.index("task_start")
    assert names.index("watchdog_start") < names.index("task_start")
    # the stop sequence: stop the task; 0 V, enables low, LED red; delete the task; stop the watchdog; close
    tail = names[names.index("task_stop", len(names) - 8) :]
    assert tail == ["task_stop", "write_digital", "write_other", "task_delete", "watchdog_stop", "close"]
    assert ev[-4]["values"] == [1.0, 0.0, 0.0] and c.record()["analog"] == {"0": 0.0, "1": 0.0}
    assert_safe(c.record())


def test_wait_mode_is_for_the_virtual_twin_only():
    from halfquad_gym.hardware import SimulatedHILError

    with pytest.raises(ValueError, match="buffer_overflow.*'wait' is for the QLabs twin only"):
        HardwareConfig(buffer_overflow="wait")
    c = card()
    task = c.task_create_reader(10, None, 0, np.array([3], dtype=np.uint32), 1, None, 0, None, 0)
    with pytest.raises(SimulatedHILError) as err:
        c.task_set_buffer_overflow_mode(task, SimulatedHIL.OVERFLOW_CODES["wait"])
    assert "not supported by hardware cards" in err.value.get_error_message()


@pytest.mark.parametrize("board, mode", [("0", "error"), ("0@tcpip://localhost:18950", "wait")])
def test_overflow_modes_on_the_device_and_on_the_virtual_twin(board, mode):
    """A host stall of 3 s with a 1 s reader buffer: on a device the next read fails (the
    error mode hides no lateness); the QLabs twin waits for the host instead, its
    simulation standing still with the buffer full, and every sample is read in order."""
    from halfquad_gym.hardware import SimulatedHILError

    c = card(card_identifier=board)
    cfg = HardwareConfig(board=board)
    assert cfg.resolved_buffer_overflow == mode
    k = SimulatedHIL.OVERFLOW_CODES[mode]
    task = c.task_create_reader(500, None, 0, np.array([3], dtype=np.uint32), 1, None, 0, None, 0)
    c.task_set_buffer_overflow_mode(task, k)
    c.task_start(task, 0, 500.0, -1)
    c.advance(3.0)
    enc = np.zeros(1, dtype=np.int32)
    if mode == "error":
        with pytest.raises(SimulatedHILError) as err:
            c.task_read(task, 1, None, enc, None, None)
        assert err.value.error_code == -111
        return
    assert len(c._queue) == 500 and c.samples["t"][-1] == pytest.approx(1.0, abs=0.003)
    assert c.task_read(task, 500, None, np.zeros(500, dtype=np.int32), None, None) == 500
    c.advance(0.1)  # reading made room: the twin runs again, from where it stood
    assert c.samples["t"][-1] == pytest.approx(1.1, abs=0.003)


def test_qlabs_card_runs_the_same_code_path(tmp_path, capsys):
    from agents.cli import main

    log = tmp_path / "card.json"
    args = ["run", "--policy", "lqi", "--hardware", "--simulated-card", "--virtual-clock", "--card", "qlabs"]
    assert main([*args, "--qlabs-port", "18930", "--csv", str(tmp_path / "r.csv"), "--card-log", str(log),
                 "--json", str(tmp_path / "s.json")]) == 0  # fmt: skip
    rec = json.load(open(log))
    assert (rec["card"], rec["board"]) == ("quanser_aero2_usb", "0@tcpip://localhost:18930")
    assert {e["mode"] for e in rec["events"] if e["event"] == "task_start"} == {"wait"}
    (score,) = json.load(open(tmp_path / "s.json"))["records"]
    assert score["passed"]
    assert_safe(rec)
    assert main(["run", "--policy", "lqi", "--qlabs-port", "1"]) == 2
    assert "--qlabs-port only makes sense with --card qlabs" in capsys.readouterr().err


@pytest.mark.parametrize("source", ["encoder_velocity", "gyro"])
def test_the_observation_and_the_checks_use_the_chosen_rate_source(source, tmp_path):
    c = card()
    cfg = replace(HardwareConfig(), rate_source=source, trip_log=str(tmp_path / "trip.csv"))
    with HardwarePlant(0.02, config=cfg, card=c) as p:
        p.reset(0.0)
        for _ in range(30):
            p.apply(8.0)
        _, rate = p.measure()
        sample = c._read_sensors()
        expect = c._other_value(3002 if source == "gyro" else 14003, sample)
        scale = 1.0 if source == "gyro" else 2 * math.pi / 4096
        # the gyro has noise, so compare its last reading through the plant's own read of the same channel
        assert rate == pytest.approx(expect * scale, abs=0.05 if source == "gyro" else 1e-9)
    # a gyro on the wrong axis trips the plant only when the gyro is the rate source
    wrong = replace(cfg, gyro_channel=3001)
    with HardwarePlant(0.02, config=wrong, card=card()) as p:
        if source == "gyro":
            with pytest.raises(SafetyTrip, match="gyro rate"):
                for _ in range(200):
                    p.apply(10.0)
        else:
            for _ in range(200):
                p.apply(10.0)


def test_hardware_config_round_trips_and_rejects_bad_files(tmp_path):
    cfg = replace(HardwareConfig(), rate_source="gyro", gyro_channel=3000, gyro_sign=-1.0, motor_signs=(1.0, -1.0))
    cfg.save(tmp_path / "aero.json", check={"ok": True})
    assert HardwareConfig.load(tmp_path / "aero.json") == cfg
    (tmp_path / "bad.json").write_text(json.dumps({"format": "halfquad-hardware-config-1", "config": {"gyro": 1}}))
    with pytest.raises(ValueError, match="unknown HardwareConfig field.*'gyro'"):
        HardwareConfig.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(ValueError, match="not a hardware config"):
        HardwareConfig.load(tmp_path / "other.json")


def test_reset_recovers_after_a_card_error():
    """After the reader's overflow error (a host stall past its 1 s buffer) the outputs are
    at 0 V with the amplifiers off, and the next ``reset`` starts a fresh task that runs."""
    from halfquad_gym.hardware import SimulatedHILError

    c = _Stalling(after=200, stall=1.5)
    with HardwarePlant(0.02, card=c) as p:
        with pytest.raises(SimulatedHILError) as err:
            for _ in range(100):
                p.apply(6.0)
        assert err.value.error_code == -111
        assert c._motor_voltage() == 0.0 and set(c.digital.values()) == {0}
        p.reset(0.0)
        for _ in range(20):
            assert p.apply(6.0) == 6.0
        assert c._motor_voltage() == 6.0 and not c.watchdog_is_expired()
    assert_safe(c.record())


def test_hardware_env_names_its_own_keywords_when_one_is_wrong():
    """A misspelt keyword fails before any card opens, and the message lists card, board,
    voltage_limit, config and homing beside the task's keywords."""
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['bogus'\]") as err:
        gym.make("HalfQuadYawHardware-v1", bogus=1)
    for word in ("card", "board", "voltage_limit", "config", "homing", "profile", "reference"):
        assert f"'{word}'" in str(err.value)


# -- one description per device, and the renamed keywords ----------------------------------
def test_one_card_description_per_device_feeds_the_config_and_the_simulated_card(monkeypatch):
    from halfquad_gym.hardware import AERO2, CARDS, CardDescription, SimulatedHILError, card_description
    from halfquad_gym.hardware.config import channels

    cfg = HardwareConfig()
    assert (cfg.card, cfg.motor_channels, cfg.enable_channels, cfg.encoder_channel, cfg.counts_per_rev) == (
        AERO2.card_type,
        AERO2.analog_outputs,
        AERO2.digital_outputs,
        AERO2.yaw_encoder,
        AERO2.yaw_counts_per_rev,
    )
    assert (cfg.velocity_channel, cfg.led_channels, cfg.gyro_channel in AERO2.gyro) == (
        AERO2.yaw_velocity, AERO2.led, True)  # fmt: skip
    assert SimulatedHIL.CARD_TYPES == ("quanser_aero2_usb", "quanser_aero_usb")
    for d in CARDS.values():
        c = card(card_type=d.card_type)
        out = np.zeros(len(d.other_inputs))
        c.read_other(channels(*d.other_inputs), len(d.other_inputs), out)
        assert c.map is card_description(d.card_type) and out[d.other_inputs.index(d.accelerometer[2])] == -9.81
        c.close()
    with pytest.raises(SimulatedHILError) as exc:
        card(card_type="quanser_qube")
    assert exc.value.get_error_message() == ("unknown card type 'quanser_qube'; this card is quanser_aero2_usb "
                                             "(Aero 2), quanser_aero_usb (Aero 1)")  # fmt: skip
    with pytest.raises(SimulatedHILError) as exc:
        card(card_type="quanser_aero_usb", card_identifier="0@tcpip://localhost:18950")
    assert exc.value.get_error_message() == "QLabs has no virtual Aero 1: card type ['quanser_aero2_usb (Aero 2)']"
    with pytest.raises(ValueError, match=r"unknown card type 'x'; known: quanser_aero2_usb \(Aero 2\)"):
        card_description("x")
    # a new device is one more entry: its own channels, no other change
    narrow = CardDescription("Aero 3", "quanser_aero3_usb", encoders=(0, 3), led=None)
    monkeypatch.setitem(CARDS, "aero3", narrow)
    c = card(card_type="quanser_aero3_usb")
    with pytest.raises(SimulatedHILError) as exc:
        c.read_encoder(channels(1), 1, np.zeros(1, dtype=np.int32))
    assert "encoder channels" in exc.value.get_error_message()
    assert c.map.other_outputs == ()
    c.close()


def test_renamed_keywords_warn_and_keep_working(tmp_path):
    log = tmp_path / "card.json"
    with pytest.warns(DeprecationWarning, match=r"SimulatedHIL\(realtime=\) is deprecated .* use virtual_clock="):
        c = SimulatedHIL(realtime=False)
    assert c.virtual_clock and c.own_clock is not None
    c.close()
    with pytest.warns(DeprecationWarning, match=r"record_path=\) is deprecated .* use card_log="):
        c = SimulatedHIL(virtual_clock=True, record_path=str(log))
    c.close()
    assert json.loads(log.read_text())["closed"] is True
    assert SimulatedHIL().own_clock is None  # the wall clock
    with pytest.warns(DeprecationWarning, match="use resolved_buffer_overflow"):
        assert HardwareConfig().overflow_mode == "error" == HardwareConfig().resolved_buffer_overflow
