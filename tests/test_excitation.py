"""Identification that every Aero survives: programs sized from what the card shows, on Aero 1 and Aero 2 cards."""

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from halfquad_gym import excitation as ex
from halfquad_gym import identify as ident
from halfquad_gym import recording
from halfquad_gym.hardware import SimulatedHIL
from halfquad_gym.hardware.simulated import VELOCITY_WINDOW
from halfquad_gym.params import AeroParams, get_profile

AERO2 = get_profile("aero2").nominal
LAB = get_profile("lab").nominal
BUDGET = math.radians(400.0) * ex.RATE_BUDGET_FRACTION


def test_peak_rate_is_the_analytic_rate_of_a_pulse():
    """No friction, no lag: w(t) = b V tau (1 - e^(-t/tau)) at the pulse's end."""
    p = replace(LAB, coulomb_friction=0.0, static_friction=0.0)
    u = ex.free_decay_input(0.002, pulse_v=10.0, width=1.5, T=3.0)
    b, tau = 2 * abs(p.Kyp) / p.Jy, p.Jy / p.Dy
    assert ex.peak_rate(u, p, 0.002) == pytest.approx(b * 10.0 * tau * -math.expm1(-1.5 / tau), rel=1e-6)


@pytest.mark.parametrize("plant", [LAB, AERO2, replace(AERO2, Kyp=2 * AERO2.Kyp)], ids=["lab", "aero2", "2x-thrust"])
def test_the_probe_never_underestimates_how_fast_the_plant_can_go(plant):
    probe = recording.simulate(ex.probe_input(), params=plant, dt=0.002)
    fast, decel = ex.probe_plant(probe, plant)
    assert 2 * abs(fast.Kyp) / fast.Jy >= 2 * abs(plant.Kyp) / plant.Jy * 0.85  # damping and friction cost little
    assert fast.Dy == fast.coulomb_friction == fast.thrust_lag == 0.0 and decel > 0
    # and the fastest plant it implies is faster than the real one under any program
    u = ex.free_decay_input(0.002, width=1.0, T=2.5)
    assert ex.peak_rate(u, fast, 0.002) >= ex.peak_rate(u, plant, 0.002)
    assert np.max(np.abs(probe.gyro)) < math.radians(120)  # the probe itself: under 30 % of the 400 deg/s trip


def test_the_probe_refuses_a_yaw_that_never_moved():
    still = recording.simulate(
        ex.probe_input(), params=replace(LAB, static_friction=0.05, coulomb_friction=0.05), dt=0.002
    )
    with pytest.raises(ValueError, match="did not move the yaw.*halfquad check --hardware"):
        ex.probe_plant(still, LAB)


def _identify_on_card(tmp_path, card_profile, base="aero2"):
    from agents.cli import main

    log, prof = tmp_path / "card.json", tmp_path / "my_aero.json"
    code = main(
        [
            "identify",
            "--experiment",
            "all",
            "--hardware",
            "--simulated-card",
            "--virtual-clock",
            "--card-profile",
            str(card_profile),
            "--profile",
            base,
            "--bootstrap",
            "20",
            "--card-log",
            str(log),
            "--save-profile",
            str(prof),
            "--traces-out",
            str(tmp_path),
        ]
    )
    return code, json.loads(log.read_text()), prof


def _true_peak_rate(rec):
    t, yaw = np.array(rec["samples"]["t"]), np.array(rec["samples"]["yaw"])
    return float(np.max(np.abs(np.diff(yaw) / np.diff(t))))


@pytest.mark.parametrize("card_plant", ["lab", "aero2", "2x-thrust", "another-aero2"])
def test_identify_all_on_the_card_stays_inside_the_limits_and_finds_the_plant(tmp_path, card_plant):
    """``identify --experiment all --hardware`` on Aero 1 and Aero 2 cards, one with twice the Aero 2's thrust,
    and an Aero 2 that is no profile: no trip, every rate under the budget, the plant found."""
    plants = {
        "lab": LAB,
        "aero2": AERO2,
        "2x-thrust": replace(AERO2, Kyp=2 * AERO2.Kyp),
        "another-aero2": replace(
            AERO2, Dy=0.0035, thrust_lag=0.14, coulomb_friction=0.004, static_friction=0.0075, Kyp=1.1 * AERO2.Kyp
        ),
    }
    truth = plants[card_plant]
    truth.save(tmp_path / "card.json_plant.json")
    code, rec, prof = _identify_on_card(
        tmp_path, tmp_path / "card.json_plant.json", base="lab" if card_plant == "lab" else "aero2"
    )
    assert code == 0
    assert _true_peak_rate(rec) < math.radians(400.0) * 0.7  # the rate trip is 400 deg/s: well inside
    assert not any(e["event"] == "watchdog_expired" for e in rec["events"])
    p = AeroParams.load(prof)
    # what the designs use, per unit inertia (Jy is the profile's: the geometry)
    assert p.Dy / p.Jy == pytest.approx(truth.Dy / truth.Jy, rel=0.05)
    assert p.Kyp / p.Jy == pytest.approx(truth.Kyp / truth.Jy, rel=0.03)
    assert p.coulomb_friction / p.Jy == pytest.approx(truth.coulomb_friction / truth.Jy, rel=0.10)
    assert p.static_friction / p.Jy == pytest.approx(truth.static_friction / truth.Jy, rel=0.10)
    assert p.thrust_lag == pytest.approx(truth.thrust_lag, abs=0.01)
    assert (tmp_path / "probe.csv").exists()
    # the card's rate is a count difference, so the fits take it from the counts and the 95 % intervals from
    # their quantisation: never the 0.0001 % of a noise-free rate
    fields = json.loads(prof.read_text())["fields"]
    for f in ("Dy", "Kyp"):
        lo, hi = fields[f]["interval"]
        assert (hi - lo) / abs(getattr(truth, f)) > 1e-3
    # and the profile's rate sensor is that count difference, over the card's window
    assert p.velocity_window == pytest.approx(VELOCITY_WINDOW, rel=1e-9)
    assert fields["velocity_window"]["source"].startswith("identified: its encoder velocity's readings")


def test_sized_programs_keep_the_guides_staircase_on_the_guides_aero_and_drop_the_coarse_levels_on_an_aero2():
    lab_known = replace(LAB, coulomb_friction=0.5 * LAB.coulomb_friction, static_friction=0.5 * LAB.coulomb_friction)
    (_, up, _), _ = ex.sized_programs("friction", lab_known, BUDGET)
    assert np.array_equal(up, ex.friction_input(0.01))  # the guide's, coarse levels and all
    a2_known = replace(
        AERO2,
        coulomb_friction=0.5 * AERO2.coulomb_friction,
        static_friction=0.5 * AERO2.coulomb_friction,
        thrust_lag=0.0,
    )
    (_, up2, dt), _ = ex.sized_programs("friction", a2_known, BUDGET)
    assert up2.max() < 8.0 and np.all(np.diff(up2) >= 0)  # fine levels only, to a lower top
    assert ex.peak_rate(up2, a2_known, dt) <= BUDGET
    # --programs short: the guide's fine staircase alone, 100 s shorter on the guide's Aero (both directions)
    (_, short, dt), (_, down, _) = ex.sized_programs("friction", lab_known, BUDGET, steady_levels=False)
    assert np.array_equal(short, up[: short.size]) and np.array_equal(down, -short)
    assert (up.size - short.size) * dt == pytest.approx(50.0) and short.max() == up[: short.size].max() == 8.0
    with pytest.raises(ValueError, match="unknown experiment"):
        ex.sized_programs("sweep", LAB, BUDGET)
    with pytest.raises(ValueError, match="budget must be a positive rate"):
        ex.sized_programs("step", LAB, 0.0)


def test_without_steady_levels_the_coulomb_friction_comes_from_the_steps():
    res = {
        "step": {"Kyp": -0.003, "coulomb_friction_step": 0.004},
        "friction": {"static_friction": 0.008},
        "free-decay": {"Dy": 0.002, "coulomb_friction": 0.0045},
    }
    assert ident.estimated_fields(res)["coulomb_friction"] == ("step", "coulomb_friction_step")
    assert ident.fitted_plant(AERO2, res).coulomb_friction == 0.004
    res["friction"]["coulomb_friction"] = 0.0042
    assert ident.fitted_plant(AERO2, res).coulomb_friction == 0.0042


class _LateHost(SimulatedHIL):
    """A real-time card whose host falls behind now and then: every ``every``-th read costs ``stall`` s."""

    def __init__(self, every=25, stall=0.008, **kw):
        super().__init__(virtual_clock=False, **kw)
        self.every, self.stall, self.reads = every, stall, 0

    def task_read(self, *a):
        self.reads += 1
        if self.reads % self.every == 0:
            time.sleep(self.stall)
        return super().task_read(*a)


def test_open_loop_programs_survive_a_late_host_and_record_what_the_motors_saw():
    """Every 25th read 8 ms late (4 periods at 500 Hz): a closed loop trips on it, an open-loop program does not,
    and its voltage column is what the card's motors saw, sample by sample."""
    from halfquad_gym.hardware import HardwarePlant, SafetyTrip

    u = ex.step_input(0.002, 6.0, t_on=0.2, T=1.5)
    c = _LateHost(profile="lab")
    with HardwarePlant(0.002, card=c) as p:
        tr = recording.record(p, u, 0.002)
        assert p.missed_deadlines > 0.1 * p.periods  # beyond what a closed loop allows
        with pytest.raises(SafetyTrip, match="periods were late"):
            p.reset(None)
            for _ in range(400):
                p.apply(1.0)
    seen = np.array(c.samples["voltage"])
    t_card = np.array(c.samples["t"])
    # the program's samples on the card: its last len(u) + 1 samples before the park, by time
    start = np.flatnonzero(np.isclose(seen, 6.0))[0]
    i0 = start - int(round(0.2 / 0.002))
    meant = u
    got = tr.voltage[:-1]
    assert not np.array_equal(got, meant)  # the late writes took effect late ...
    # ... and the trace says when: the motors saw its voltage over each period (to one sample at an edge)
    saw = seen[i0 + 1 : i0 + 1 + len(u)]
    assert np.mean(got == saw) > 0.99 and t_card[i0 + 1] > 0


@pytest.mark.slow  # about 25 s of real time on a loaded host; .ci/run's slow step runs it
def test_identify_on_a_loaded_host_completes_and_stays_exact(tmp_path):
    """``identify --hardware`` in real time with a CPU-bound process beside it (on 2 cores it stopped 3 of 3 times
    on late periods before the programs ran open loop), run as a user runs it: a process of its own."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])]  # one other job, as on a lab PC
    try:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "agents.cli",
                "identify",
                "--experiment",
                "step",
                "--hardware",
                "--simulated-card",
                "--bootstrap",
                "0",
                "--json",
                str(tmp_path / "r.json"),
            ],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        for h in hogs:
            h.kill()
    assert out.returncode == 0, out.stderr
    res = json.loads((tmp_path / "r.json").read_text())
    assert res["step"]["Kyp"] == pytest.approx(LAB.Kyp, rel=0.02)


def _true_yaw_at_episode_samples(rec, rows, per=10):
    """The card's true yaw at each row of a run's CSV: the rows' voltages located in the card's own record.

    The offset is where the most periods' voltages equal what the card's motors saw at mid-period; a write
    that a busy host sent late shows at mid-period as the one before, so a few periods may differ.
    """
    v_card, y_card = np.array(rec["samples"]["voltage"]), np.array(rec["samples"]["yaw"])
    v_run = rows[:, 1]
    n = len(v_run) - 1
    best, off = -1.0, 0
    for o in range(0, len(v_card) - per * n):
        hits = float(np.mean(np.abs(v_card[o + per // 2 : o + per // 2 + per * n : per] - v_run[:n]) < 1e-6))
        if hits > best:
            best, off = hits, o
            if hits == 1.0:
                break
    assert best > 0.98  # the run's voltages are the card's, period for period
    return y_card[off : off + per * (n + 1) : per]


@pytest.mark.slow  # the loop by hand; .ci/run runs it, beside autotune's (tests/test_autotune.py)
def test_the_loop_on_an_aero2_card_meets_the_specs_on_its_true_yaw(tmp_path):
    """On an Aero 2 that is no profile (with its rotor lag): identify it, design LQI on the result, run it in
    real time; the specs hold on the card's true yaw, not only on its encoder."""
    from agents.cli import main
    from halfquad_gym.metrics import step_metrics

    truth = replace(
        AERO2, Dy=0.0035, thrust_lag=0.14, coulomb_friction=0.004, static_friction=0.0075, Kyp=1.1 * AERO2.Kyp
    )
    truth.save(tmp_path / "card_plant.json")
    card = ["--hardware", "--simulated-card", "--card-profile", str(tmp_path / "card_plant.json")]
    prof = tmp_path / "my_aero.json"
    assert (
        main(
            [
                "identify",
                "--experiment",
                "all",
                *card,
                "--virtual-clock",
                "--profile",
                "aero2",
                "--bootstrap",
                "20",
                "--save-profile",
                str(prof),
            ]
        )
        == 0
    )
    assert main(["design", "lqi", "--profile", str(prof)]) == 0
    log = tmp_path / "card.json"
    assert (
        main(
            [
                "run",
                "--policy",
                "lqi",
                "--profile",
                str(prof),
                *card,
                "--csv",
                str(tmp_path / "run.csv"),
                "--card-log",
                str(log),
                "--json",
                str(tmp_path / "run.json"),
            ]
        )
        == 0
    )
    (scored,) = json.loads((tmp_path / "run.json").read_text())["records"]
    assert scored["passed"], scored
    rows = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    y = _true_yaw_at_episode_samples(json.loads(log.read_text()), rows)
    t, ref = rows[:, 0], rows[:, 4]
    k, end = (int(i) + 1 for i in np.flatnonzero(np.diff(ref))[:2])  # the scored step at 10 s, to the next at 20 s
    m = step_metrics(t[k:end] - t[k], y[k:end], ref[k - 1], ref[k], rows[k:end, 1])
    assert m.steady_state_error_deg == pytest.approx(scored["steady_state_error_deg"], abs=0.2)  # encoder vs true
    assert all(m.checks.values()), m
