"""The hardware config: the Aero 2's wiring by default, bad values and files refused, the SDK's absence named.

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import json
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from hardware_helpers import ROOT, card

import halfquad_gym  # noqa: F401  (registers the envs)
from halfquad_gym.hardware import (
    HIL_INSTALL,
    HardwareConfig,
    HardwarePlant,
    HardwareUnavailable,
    SimulatedHIL,
)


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


@pytest.mark.parametrize("flag", ["--simulated-card", "--virtual-clock"])
def test_card_flags_need_hardware(flag, capsys):
    from agents.cli import main

    assert main(["run", "--policy", "lqi", flag]) == 2
    assert f"{flag} only makes sense with --hardware" in capsys.readouterr().err
    assert main(["run", "--policy", "lqi", "--simulated-card", "--virtual-clock"]) == 2
    assert "--virtual-clock, --simulated-card only make sense with --hardware" in capsys.readouterr().err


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
        AERO2.yaw_velocity,
        AERO2.led,
        True,
    )
    assert SimulatedHIL.CARD_TYPES == ("quanser_aero2_usb", "quanser_aero_usb")
    for d in CARDS.values():
        c = card(card_type=d.card_type)
        out = np.zeros(len(d.other_inputs))
        c.read_other(channels(*d.other_inputs), len(d.other_inputs), out)
        assert c.map is card_description(d.card_type) and out[d.other_inputs.index(d.accelerometer[2])] == -9.81
        c.close()
    with pytest.raises(SimulatedHILError) as exc:
        card(card_type="quanser_qube")
    assert exc.value.get_error_message() == (
        "unknown card type 'quanser_qube'; this card is quanser_aero2_usb (Aero 2), quanser_aero_usb (Aero 1)"
    )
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
