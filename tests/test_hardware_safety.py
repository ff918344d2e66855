"""The safety stops (halfquad_gym.hardware.safety) and every exit path: exceptions, signals, exit, the
watchdog, the rate, the wiring and late-period trips, and host stalls.

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import csv
import json
import math
import signal
import subprocess
import sys
import time
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from hardware_helpers import ROOT, SCRIPT, Raising, Slow, _Stalling, assert_safe, card

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.benchmark import run_episode
from halfquad_gym.hardware import (
    HalfQuadYawHardwareEnv,
    HardwareConfig,
    HardwarePlant,
    SafetyTrip,
)
from halfquad_gym.params import get_profile


def test_exception_in_the_policy_leaves_the_outputs_safe():
    c = card()
    env = gym.make("HalfQuadYawHardware-v1", card=c, schedule="lab_square")
    with pytest.raises(RuntimeError, match="policy failure"):
        try:
            run_episode(Raising(100), env)
        finally:
            env.close()
    assert_safe(c.record())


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
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, schedule="step")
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


def test_late_periods_trip(tmp_path):
    c = card(virtual_clock=False, profile="ideal")
    cfg = replace(HardwareConfig(), trip_log=str(tmp_path / "trip.csv"))
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, schedule="step", episode_seconds=5.0)
    with pytest.raises(SafetyTrip, match="periods were late"):
        run_episode(Slow(), env)
    assert env.unwrapped.hardware.missed_deadlines > 5
    env.close()
    assert_safe(c.record())


# -- identify -> design -> run ----------------------------------------------------------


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
    env = gym.make("HalfQuadYawHardware-v1", card=c, schedule="lab_square", episode_seconds=1.0)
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
    from halfquad_gym import traces

    c = card()
    monkeypatch.setattr(identify_command, "make_card", lambda args, cfg: c)
    stalls = []
    save = traces.save_csv

    def slow_save(trace, path):
        c.advance(0.5)  # a loaded machine: 437 ms for one CSV was seen
        stalls.append(path)
        save(trace, path)

    monkeypatch.setattr(traces, "save_csv", slow_save)
    args = ["identify", "--experiment", "all", "--hardware", "--simulated-card", "--virtual-clock"]
    assert main([*args, "--traces-out", str(tmp_path / "traces")]) == 0
    assert len(stalls) == 7  # the probe, free-decay, three steps, friction up and down
    assert not any(e["event"] == "watchdog_expired" for e in c.events)
    assert_safe(c.record())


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
