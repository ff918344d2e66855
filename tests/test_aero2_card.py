"""An Aero 2 behind the simulated card: its lag and encoder velocity, the banging stop, the optional calls a
card refuses, and a board another process holds."""

import inspect
import json
import math
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from halfquad_gym.hardware import HalfQuadYawHardwareEnv, HardwareConfig, HardwarePlant, SafetyTrip, SimulatedHIL
from halfquad_gym.hardware.simulated import UNSUPPORTED_CODES, VELOCITY_WINDOW, SimulatedHILError
from halfquad_gym.params import get_profile

ROOT = Path(__file__).resolve().parents[1]


def card(**kw):
    kw.setdefault("virtual_clock", True)
    return SimulatedHIL(**kw)


def safe(rec):
    return rec["closed"] and rec["motor_voltage"] == 0.0 and all(v == 0 for v in rec["digital"].values())


def test_aero2_card_runs_the_aero2_plant_with_its_lag():
    c = card(profile="aero2")
    assert c.params == get_profile("aero2").nominal and c.params.thrust_lag == 0.16
    with HardwarePlant(0.002, card=c) as p:
        p.reset(0.0)
        n = int(0.16 / 0.002)
        for _ in range(n):
            p.apply(10.0)
        # after one lag time constant the drive is at 1 - 1/e of the step: the rate grew as the lagged drive says
        b = 2 * abs(c.params.Kyp) / c.params.Jy
        T = c.params.thrust_lag
        t = n * 0.002
        lagged = b * 10.0 * (t - T * (1 - math.exp(-t / T)))  # no friction or damping: an upper bound
        true_rate = float(c._plant.state.omega)
        assert 0.5 * lagged < true_rate < lagged
        assert true_rate < 0.7 * b * 10.0 * t  # well below the unlagged plant's


def test_encoder_velocity_is_count_differences_not_the_true_rate():
    c = card(profile="aero2")  # a card's count difference, over VELOCITY_WINDOW, is the default
    assert inspect.signature(SimulatedHIL).parameters["velocity_window"].default == VELOCITY_WINDOW == 0.02
    q = 2 * math.pi / 4096
    with HardwarePlant(0.002, card=c) as p:
        p.reset(0.0)
        seen = []
        for _ in range(300):
            p.apply(6.0)
            counts_per_s = c._other_value(14003, c._read_sensors())
            seen.append((counts_per_s, float(c._plant.state.omega)))
    v = np.array(seen)
    # whole counts per 20 ms window: multiples of 50 counts/s
    assert np.allclose(v[:, 0] / 50.0, np.round(v[:, 0] / 50.0))
    # it follows the true rate on average, but it is not the true rate
    moving = v[:, 1] > 0.3
    assert np.mean(v[moving, 0] * q) == pytest.approx(np.mean(v[moving, 1]), rel=0.05)
    assert np.max(np.abs(v[moving, 0] * q - v[moving, 1])) > 0.5 * 50 * q  # off by up to a count per window


class _Banging:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        k = 0 if state is None else int(state) + 1
        return np.array([[1.0 if (k // 5) % 2 == 0 else -1.0]], dtype=np.float32), k


def test_banging_between_the_limits_trips_before_the_reversal_that_makes_n(tmp_path):
    c = card(profile="aero2")
    cfg = replace(HardwareConfig(), trip_log=str(tmp_path / "trip.csv"))
    env = HalfQuadYawHardwareEnv(card=c, config=cfg, schedule="step")
    obs, _ = env.reset(seed=0)
    pol, state = _Banging(), None
    with pytest.raises(
        SafetyTrip,
        match=r"reversed 3 times within 3 s .* 90 ?% of the 24 V limit.*5\.7 A.*"
        r"max_reversals \(0 turns it off\)",
    ):
        for _ in range(200):
            a, state = pol.predict(obs, state)
            obs, *_ = env.step(a[0])
    assert state == 15  # reversals at steps 5 and 10; the one at 15 is never written
    seen = np.array(c.samples["voltage"])
    strong = np.sign(seen[np.abs(seen) >= 0.9 * 24.0])
    assert np.count_nonzero(np.diff(strong)) == 2  # the motors saw two reversals, not the third
    assert c._motor_voltage() == 0.0
    env.close()
    assert safe(c.record())


def test_banging_stop_can_be_turned_off_and_leaves_the_baselines_alone():
    from baselines import make_baseline
    from halfquad_gym.benchmark import run_episode

    c = card(profile="aero2")
    env = HalfQuadYawHardwareEnv(
        card=c, config=replace(HardwareConfig(), max_reversals=0), schedule="step", episode_seconds=1.0
    )
    obs, _ = env.reset(seed=0)
    pol, state = _Banging(), None
    for _ in range(49):
        a, state = pol.predict(obs, state)
        obs, *_ = env.step(a[0])
    env.close()
    for name in ("lqi", "mpc"):
        c = card(profile="aero2")
        env = HalfQuadYawHardwareEnv(card=c, schedule="lab_square", episode_seconds=20.0)
        run_episode(make_baseline(name, 0.02, get_profile("aero2").nominal), env)  # no trip
        env.close()
    with pytest.raises(ValueError, match="max_reversals"):
        HardwareConfig(max_reversals=-1)


def test_the_lab_agent_on_an_aero2_card_is_stopped(tmp_path, capsys):
    """The shipped agent was trained on ``lab``; on an Aero 2 it swings at +/-24 V. ``run --hardware`` stops it."""
    from agents.cli import main

    log = tmp_path / "card.json"
    code = main(
        [
            "run",
            "--policy",
            "pretrained",
            "--hardware",
            "--simulated-card",
            "--virtual-clock",
            "--card-profile",
            "aero2",
            "--csv",
            str(tmp_path / "r.csv"),
            "--card-log",
            str(log),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    assert "the policy is banging between the limits" in err and "max_reversals" in err
    rec = json.load(open(log))
    assert safe(rec)
    rows = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    volts = rows[:, 1]
    assert np.max(np.abs(volts)) > 0.9 * 24.0  # it did bang: the stop is what ended it
    # lab_square steps at t = 10 s; on the Aero 2 the agent then swings at +/-24 V for about 7 s: stopped in 3.5
    assert 10.0 < rows[-1, 0] < 13.5


@pytest.mark.parametrize(
    "refused", [["set_analog_output_ranges"], ["set_encoder_quadrature_mode"], sorted(UNSUPPORTED_CODES)]
)
def test_a_card_that_refuses_optional_calls_still_runs(refused):
    from baselines import make_baseline
    from halfquad_gym.benchmark import run_episode

    c = card(profile="lab", unsupported=refused)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        env = HalfQuadYawHardwareEnv(card=c, schedule="lab_square", episode_seconds=20.0)
    notes = [str(x.message) for x in w if "does not support" in str(x.message)]
    assert len(notes) == len(refused)  # once each
    assert all(f"SimulatedHILError {UNSUPPORTED_CODES[n]}" in m for n, m in zip(refused, notes, strict=True))
    assert env.unwrapped.hardware.unsupported == refused
    card_score = run_episode(make_baseline("lqi", 0.02), env)
    env.close()
    assert card_score.records and all(r["passed"] for r in card_score.records)
    assert safe(c.record())


def test_a_refused_call_that_is_not_optional_stays_fatal():
    class NoWatchdog(SimulatedHIL):
        def watchdog_set_analog_expiration_state(self, *a):
            raise SimulatedHILError(-94, "The function is not supported.")

    c = NoWatchdog(profile="lab", virtual_clock=True)
    with pytest.raises(SimulatedHILError):
        HardwarePlant(0.02, card=c)
    assert safe(c.record())
    with pytest.raises(ValueError, match="optional calls a card may refuse"):
        card(unsupported=["task_start"])


def test_a_second_run_on_a_held_board_is_a_setup_error_and_the_first_goes_on(tmp_path):
    held = SimulatedHIL(virtual_clock=True, exclusive=True)
    with pytest.raises(SimulatedHILError) as e:
        SimulatedHIL(virtual_clock=True, exclusive=True)
    assert e.value.error_code == -109
    SimulatedHIL(virtual_clock=True, card_identifier="1", exclusive=True).close()  # another board is free
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "agents.cli",
            "run",
            "--policy",
            "lqi",
            "--hardware",
            "--simulated-card",
            "--virtual-clock",
            "--csv",
            str(tmp_path / "r.csv"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert "-109" in out.stderr and "Another program holds the card" in out.stderr and "stop it first" in out.stderr
    assert "outputs at 0 V" not in out.stderr and "Is the Aero connected" not in out.stderr
    assert not (tmp_path / "r.csv").exists()
    # the first holder was not disturbed: it runs an episode and closes safely
    with HardwarePlant(0.02, card=held) as p:
        p.reset(0.0)
        for _ in range(50):
            p.apply(5.0)
    assert safe(held.record())
    SimulatedHIL(virtual_clock=True, exclusive=True).close()  # released
