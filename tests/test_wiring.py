"""The wiring self-test (``halfquad check --hardware``) on simulated Aeros with planted faults."""

import json
from dataclasses import replace
from pathlib import Path

import pytest
from hardware_helpers import assert_safe

from halfquad_gym.hardware import HardwareConfig, SimulatedHIL
from halfquad_gym.wiring import check_wiring

AERO2 = HardwareConfig()


def card(**kw):
    return SimulatedHIL(virtual_clock=True, **kw)


def test_a_correct_aero_passes_and_the_gyro_axis_is_found():
    c = card()
    r = check_wiring(card=c)
    assert r.ok, r.faults
    assert (r.config.rate_source, r.config.gyro_channel, r.config.gyro_sign) == ("gyro", 3002, 1.0)
    assert r.rates["14003"]["follows"] and abs(r.rates["14003"]["gain"] - 1.0) < 0.05
    assert not r.rates["3000"]["follows"] and not r.rates["3001"]["follows"]
    assert r.pulses["+moved_deg"] > 1.0 and r.pulses["-moved_deg"] < -1.0
    assert set(r.channels) >= {"encoder 3", "other 3002", "other 4002", "other 14003", "current 0 (A)"}
    assert r.timing["missed_deadlines"] == 0
    rec = c.record()
    assert_safe(rec)
    assert max(abs(v) for w in rec["writes"]["analog"] for v in w["values"]) <= 3.0  # pulses of at most 3 V


@pytest.mark.parametrize("channel, sign", [(3000, -1.0), (3001, 1.0), (3002, -1.0)])
def test_a_gyro_on_another_axis_or_with_the_other_sign_is_found(channel, sign):
    r = check_wiring(card=card(wiring=replace(AERO2, gyro_channel=channel, gyro_sign=sign)))
    assert r.ok, r.faults
    assert (r.config.gyro_channel, r.config.gyro_sign) == (channel, sign)


def test_swapped_motor_signs_are_a_fault_naming_the_fix():
    c = card(wiring=replace(AERO2, motor_signs=(1.0, -1.0)))
    r = check_wiring(card=c)
    assert not r.ok and r.config is None
    assert r.faults == ["positive voltage turned the yaw negative: set motor_signs to (+1, -1) or swap the leads"]
    assert_safe(c.record())
    # the fix the fault names: the same Aero passes with those signs
    assert check_wiring(replace(AERO2, motor_signs=(1.0, -1.0)), card=card(wiring=c.wiring)).ok


def test_a_dead_encoder_is_a_fault():
    r = check_wiring(card=card(faults={"dead_encoder"}))
    assert not r.ok and "the yaw encoder (channel 3) did not count while the gyro saw the yaw turn" in r.faults[0]


def test_a_card_that_stays_late_is_a_fault():
    r = check_wiring(card=card(read_latency=0.003))  # each read costs more than the 2 ms sample period
    assert not r.ok and any("periods were late" in f for f in r.faults), r.faults
    assert any("the loop ran late at 500 Hz" in f for f in r.faults)


def test_a_moving_yaw_is_refused_before_any_pulse():
    c = card()
    c._plant.state = c._plant.state._replace(omega=0.5)  # someone pushed the Aero
    r = check_wiring(card=c)
    assert not r.ok and r.faults[0].startswith("the yaw is moving")
    assert all(v == 0.0 for w in c.record()["writes"]["analog"] for v in w["values"])  # not one volt applied


def test_pulses_are_limited_to_3_volts():
    with pytest.raises(ValueError, match=r"pulse_voltage=5.0 V; allowed \(0, 3\] V"):
        check_wiring(card=card(), pulse_voltage=5.0)


def test_cli_check_writes_the_config_that_a_run_then_uses(tmp_path, capsys):
    """The acceptance loop: a miswired Aero (gyro on 3000, reversed); the check finds it
    and writes aero.json; ``run --hardware-config aero.json`` then reads the yaw rate
    from the right axis and meets the specs, where the default gyro axis trips."""
    from agents.cli import main

    wiring = tmp_path / "wiring.json"
    replace(AERO2, gyro_channel=3000, gyro_sign=-1.0).save(wiring)
    sim = ["--hardware", "--simulated-card", "--virtual-clock", "--card-wiring", str(wiring)]
    out = tmp_path / "aero.json"
    assert main(["check", *sim, "--write-config", str(out), "--json", str(tmp_path / "report.json")]) == 0
    printed = capsys.readouterr().out
    assert "| 3000 | -1.0" in printed and "wrote" in printed
    cfg = HardwareConfig.load(out)
    assert (cfg.rate_source, cfg.gyro_channel, cfg.gyro_sign) == ("gyro", 3000, -1.0)
    assert json.load(open(out))["check"]["ok"] and json.load(open(tmp_path / "report.json"))["ok"]
    run = ["run", "--policy", "lqi", *sim, "--csv", str(tmp_path / "r.csv"), "--json", str(tmp_path / "s.json")]
    assert main([*run, "--hardware-config", str(out)]) == 0
    (rec,) = json.load(open(tmp_path / "s.json"))["records"]
    assert rec["passed"], rec
    # the same run with the gyro where the defaults guess it: the encoder and the gyro disagree
    guess = tmp_path / "guess.json"
    replace(cfg, gyro_channel=3002, gyro_sign=1.0, trip_log=str(tmp_path / "trip.csv")).save(guess)
    assert main([*run, "--hardware-config", str(guess)]) == 3
    assert "disagreed" in capsys.readouterr().err and (tmp_path / "trip.csv").exists()


def test_cli_check_keeps_its_config_in_the_user_folder_and_the_working_directory_stays_clean(
    tmp_path, monkeypatch, capsys
):
    """The README's ``check --hardware --simulated-card`` writes nothing where it runs: the config
    goes to the user folder, the simulated card's apart from a real Aero's, and the next
    ``--hardware --simulated-card`` command reads it (and says so)."""
    from agents.cli import main
    from halfquad_gym.hardware import default_config_path

    home, work = tmp_path / "home", tmp_path / "work"
    work.mkdir()
    monkeypatch.setenv("HALFQUAD_HOME", str(home))
    monkeypatch.chdir(work)
    wiring = tmp_path / "wiring.json"
    replace(AERO2, gyro_channel=3000, gyro_sign=-1.0).save(wiring)
    sim = ["--hardware", "--simulated-card", "--virtual-clock", "--card-wiring", str(wiring)]
    assert main(["check", *sim]) == 0
    kept = home / "simulated-aero.json"
    assert default_config_path(simulated=True) == kept and default_config_path() == home / "aero.json"
    assert default_config_path(qlabs=True) == home / "qlabs-aero.json"  # the twin's apart from the device's
    printed = capsys.readouterr().out
    assert f"wrote {kept}" in printed
    # which rate is the card's and which the control loop's
    assert "timing: the card sampling at 500 Hz, the control period 0.02 s (50 Hz): 0 of" in printed, printed
    assert kept.is_file() and not (home / "aero.json").exists() and list(work.iterdir()) == []
    assert HardwareConfig.load(kept).gyro_channel == 3000
    # the miswired card's run passes only with the kept config, read without --hardware-config
    assert (
        main(["run", "--policy", "lqi", *sim, "--csv", str(tmp_path / "r.csv"), "--json", str(tmp_path / "s.json")])
        == 0
    )
    assert f"hardware config: {kept} (from halfquad check" in capsys.readouterr().err
    (rec,) = json.load(open(tmp_path / "s.json"))["records"]
    assert rec["passed"], rec
    assert list(work.iterdir()) == []


def test_a_trip_log_on_auto_goes_to_the_user_folder_one_file_per_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("HALFQUAD_HOME", str(tmp_path))
    cfg = HardwareConfig()
    assert cfg.trip_log == "auto"
    assert cfg.trip_log_path(0.0).parent == tmp_path / "trips"
    assert cfg.trip_log_path(0.0) != cfg.trip_log_path(3600.0)
    assert replace(cfg, trip_log="t.csv").trip_log_path(0.0) == Path("t.csv")
    assert replace(cfg, trip_log=None).trip_log_path(0.0) is None
    with pytest.raises(ValueError, match=r"trip_log=''.*allowed: 'auto', a file path or None"):
        replace(cfg, trip_log="")


def test_cli_check_fault_exits_1_and_writes_nothing(tmp_path, capsys):
    from agents.cli import main

    wiring = tmp_path / "wiring.json"
    replace(AERO2, motor_signs=(1.0, -1.0)).save(wiring)
    sim = ["--hardware", "--simulated-card", "--virtual-clock", "--card-wiring", str(wiring)]
    assert main(["check", *sim, "--write-config", str(tmp_path / "aero.json")]) == 1
    assert "set motor_signs to (+1, -1) or swap the leads" in capsys.readouterr().err
    assert not (tmp_path / "aero.json").exists()
    assert main(["check", *sim, "--motor-signs", "1", "-1", "--write-config", str(tmp_path / "aero.json")]) == 0
    assert HardwareConfig.load(tmp_path / "aero.json").motor_signs == (1.0, -1.0)
    assert main(["check"]) == 2 and "add --hardware" in capsys.readouterr().err


def test_cli_check_reports_a_card_error_with_quanser_message(monkeypatch, capsys):
    """A card error mid-check (a host stall overflows the reader): exit 3, the message with its
    code, and the outputs left safe."""
    from hardware_helpers import _Stalling

    from agents.cli import main
    from agents.commands import check as check_command

    c = _Stalling(after=400, stall=1.5)
    monkeypatch.setattr(check_command, "make_card", lambda args, cfg: c)
    assert main(["check", "--hardware", "--simulated-card", "--virtual-clock"]) == 3
    err = capsys.readouterr().err
    assert "stopped by SimulatedHILError -111: the reader's buffer of 500 samples overflowed" in err, err
    assert_safe(c.record())
