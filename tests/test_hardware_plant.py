"""HardwarePlant on the simulated card: SI units, the reader task, Quanser's start and stop sequence, the
overflow modes, the rate source, the card's errors, and the wrapper's buffer rules.

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from hardware_helpers import ROOT, assert_safe, card

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.benchmark import run_episode
from halfquad_gym.hardware import (
    HalfQuadYawHardwareEnv,
    HardwareConfig,
    HardwarePlant,
    SafetyTrip,
    SimulatedHIL,
)
from halfquad_gym.params import get_profile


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


def test_reader_task_at_the_control_rate():
    """``sample_rate = 1/dt`` runs the reader task at the control rate: one sample a
    period, and the checks and the watchdog reload once a period (default: 500 Hz,
    ``dt * 500`` samples a period)."""
    cfg = replace(HardwareConfig(), sample_rate=50.0)
    c = card(wiring=cfg)
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, dt=0.02, schedule="lab_square", episode_seconds=4.0)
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


def test_the_collector_is_paused_while_a_card_is_armed_and_back_after():
    """A full collection in the middle of an episode makes a period late (and a long one expires the watchdog):
    arming collects once, freezes and disables the collector; parking, closing or a trip turns it back on,
    once no card of the process is armed."""
    import gc

    assert gc.isenabled()
    a = HardwarePlant(0.02, card=card())
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    b = HardwarePlant(0.02, card=card(card_identifier="1"))
    a.park()
    assert not gc.isenabled()  # b still armed
    b.close()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    a.reset(None)  # re-armed
    assert not gc.isenabled()
    a.close()
    assert gc.isenabled()
    c = card()
    with HardwarePlant(0.02, card=c, config=replace(HardwareConfig(), max_rate_deg=1.0)) as p:
        p.reset(None)
        with pytest.raises(SafetyTrip):
            for _ in range(100):
                p.apply(24.0)
        assert gc.isenabled()  # the trip gave it back, though the plant is still open
    assert gc.isenabled()
    assert_safe(c.record())
