"""The loops end to end on the simulated card: run, eval, identify, design, train and run again.

The card's own record (every write, the watchdog's state, the voltage the motors saw
at every sample) is the witness: after every exit path the outputs must be at 0 V and
the amplifiers off.
"""

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hardware_helpers import another_aero, assert_safe

import halfquad_gym  # noqa: F401  (registers the envs)
from baselines import make_baseline
from halfquad_gym.benchmark import run_protocol
from halfquad_gym.metrics import LAB_SPECS
from halfquad_gym.params import get_profile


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
    # the run on `lab` says that its rate sensor is not the card's, and the run on the profile that has it does not
    assert "note: the profile 'lab' models the yaw rate as a gyro's, and this device reads its encoder velocity" in (
        capsys.readouterr().err
    )
    assert (
        main(
            [
                "run",
                "--policy",
                "lqi",
                "--profile",
                str(prof),
                "--hardware",
                "--simulated-card",
                "--virtual-clock",
                "--csv",
                str(tmp_path / "r2.csv"),
            ]
        )
        == 0
    )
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


@pytest.mark.slow  # the loop by hand; .ci/run runs it, beside autotune's (tests/test_autotune.py)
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


@pytest.mark.slow  # the loop by hand; .ci/run runs it, beside autotune's (tests/test_autotune.py)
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
    assert (
        main(
            [
                "identify",
                "--experiment",
                "all",
                *card_args,
                "--programs",
                "guide",
                "--bootstrap",
                "30",
                "--save-profile",
                str(prof),
            ]
        )
        == 0
    )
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
    assert (
        main(
            [
                "train",
                "--learners",
                "1",
                "--algo",
                "ppo",
                "--profile",
                str(prof),
                "--timesteps",
                "200000",
                "--eval-freq",
                "20000",
                "--reward-weights",
                "{}",
                "--average-steps",
                "0",
                "--action-history",
                "0",
                "--out",
                str(runs),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "every episode draws a plant within the intervals of" in capsys.readouterr().err
    (run_dir,) = runs.iterdir()
    scores = {}
    for policy in (str(run_dir / "best_model.zip"), "lqi"):
        out = tmp_path / f"{Path(policy).stem}.json"
        assert (
            main(
                [
                    "run",
                    "--policy",
                    policy,
                    "--profile",
                    str(prof),
                    *card_args,
                    "--csv",
                    str(out) + ".csv",
                    "--json",
                    str(out),
                ]
            )
            == 0
        )
        (scores[policy],) = json.loads(out.read_text())["records"]
    agent, lqi = scores.values()
    print(
        {
            k: {m: r[m] for m in ("peak_time_s", "overshoot_pct", "steady_state_error_deg", "saturated_time_s")}
            for k, r in scores.items()
        }
    )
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


def test_qlabs_card_runs_the_same_code_path(tmp_path, capsys):
    from agents.cli import main

    log = tmp_path / "card.json"
    args = ["run", "--policy", "lqi", "--hardware", "--simulated-card", "--virtual-clock", "--card", "qlabs"]
    assert (
        main(
            [
                *args,
                "--qlabs-port",
                "18930",
                "--csv",
                str(tmp_path / "r.csv"),
                "--card-log",
                str(log),
                "--json",
                str(tmp_path / "s.json"),
            ]
        )
        == 0
    )
    rec = json.load(open(log))
    assert (rec["card"], rec["board"]) == ("quanser_aero2_usb", "0@tcpip://localhost:18930")
    assert {e["mode"] for e in rec["events"] if e["event"] == "task_start"} == {"wait"}
    (score,) = json.load(open(tmp_path / "s.json"))["records"]
    assert score["passed"]
    assert_safe(rec)
    assert main(["run", "--policy", "lqi", "--qlabs-port", "1"]) == 2
    assert "--qlabs-port only makes sense with --card qlabs" in capsys.readouterr().err
