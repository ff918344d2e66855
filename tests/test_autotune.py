"""halfquad autotune: the whole loop on simulated cards (Aero 2, Aero 1, and an Aero that is no profile) on the
virtual clock, scored from each card's true yaw; --resume; a failed wiring check; Ctrl-C in a stage."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hardware_helpers import ROOT, SCRIPT, another_aero, assert_safe

from agents.autotune import STAGES
from agents.autotune.agent import training_plan
from agents.cli import main
from halfquad_gym.hardware import HardwareConfig
from halfquad_gym.hardware.card_record import episode_truth
from halfquad_gym.metrics import step_metrics
from halfquad_gym.params import get_profile
from halfquad_gym.traces import load_csv


def _loop(out: Path, card_profile: str, *more: str) -> int:
    return main(
        [
            "autotune",
            "--hardware",
            "--simulated-card",
            "--virtual-clock",
            "--card-profile",
            card_profile,
            "--bootstrap",
            "20",
            "--out",
            str(out),
            *more,
        ]
    )


def _true_lab_square(run_dir: Path, name: str) -> dict:
    """The device run's lab_square step scored independently, from the card's own record of its true yaw."""
    tr = load_csv(run_dir / f"{name}.csv")
    truth = episode_truth(json.loads((run_dir / f"{name}.card.json").read_text()), tr.voltage[:-1])
    k = int(round(10.0 / 0.02))  # the +90 deg step at 10 s
    m = step_metrics(
        tr.t[k:] - tr.t[k], truth["yaw"][k:], np.radians(-45.0), np.radians(45.0), u=tr.voltage[k:]
    ).as_dict()
    return m


@pytest.fixture(scope="module")
def aero2_loop(tmp_path_factory):
    out = tmp_path_factory.mktemp("autotune") / "aero2"
    code = _loop(out, "aero2")
    return out, code


def test_the_loop_on_an_aero2_card_ends_with_every_device_run_at_spec_on_the_true_yaw(aero2_loop):
    out, code = aero2_loop
    assert code == 0
    state = json.loads((out / "autotune.json").read_text())
    assert all(state["stages"][s]["done"] for s in STAGES)
    report = json.loads((out / "report.json").read_text())
    runs = {r["name"]: r for r in report["device_runs"]}
    assert sorted(runs) == ["agent", "lqi", "mpc"]
    for name, r in runs.items():
        csv = out / r["csv"]
        tr = load_csv(csv)
        assert tr.t.size == 1001 and r["completed"]
        # the episode found in the card's record: its true yaw within one encoder count of what the program read
        truth = episode_truth(json.loads((out / "runs" / f"{name}.card.json").read_text()), tr.voltage[:-1])
        assert np.max(np.abs(truth["yaw"] - tr.yaw)) <= 2 * np.pi / 4096 + 1e-12
        m = _true_lab_square(out / "runs", name)
        assert m["passed"], (name, m)  # the specs, on what the card's Aero really did
        assert r["true_yaw"]["passed"] and r["passed"], (name, r)
    assert report["training"]["init"] == "pretrained-aero2" and report["training"]["nearer"] == "aero2"
    fields = report["identified"]["fields"]
    assert fields["thrust_lag"]["value"] == pytest.approx(0.16, rel=0.1)
    assert fields["thrust_lag"]["interval"][0] <= fields["thrust_lag"]["value"] <= fields["thrust_lag"]["interval"][1]
    assert set(report["designs"]) == {"lqi", "mpc"} and report["designs"]["lqi"]["margins"]["stable"]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 4  # the fit and one figure per controller, embedded
    assert 'src="http' not in page and "<link" not in page  # nothing the page fetches: one file


def test_resume_of_a_finished_loop_runs_nothing(aero2_loop, capsys):
    out, _ = aero2_loop
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert main(["autotune", "--resume", str(out)]) == 0
    assert "every stage of" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_resume_goes_on_from_the_first_unfinished_stage_and_skips_what_was_done(aero2_loop, tmp_path, capsys):
    out, _ = aero2_loop
    copy = tmp_path / "loop"
    shutil.copytree(out, copy)
    state = json.loads((copy / "autotune.json").read_text())
    for s in ("device", "report"):  # as if stopped in the device stage, after the lqi run
        state["stages"][s] = {"runs": {"lqi": state["stages"]["device"]["runs"]["lqi"]}} if s == "device" else {}
    (copy / "autotune.json").write_text(json.dumps(state))
    (copy / "report.html").unlink()
    kept = {p: p.stat().st_mtime_ns for p in (copy / "traces").iterdir()}
    lqi_csv = (copy / "runs" / "lqi.csv").stat().st_mtime_ns
    assert main(["autotune", "--resume", str(copy)]) == 0
    text = capsys.readouterr().out
    assert "resuming" in text and "at 'device'" in text
    assert "$ halfquad identify" not in text and "$ halfquad train" not in text and "$ halfquad check" not in text
    assert "lqi: run before the interruption, kept" in text and "$ halfquad run --policy mpc" in text
    assert {p: p.stat().st_mtime_ns for p in (copy / "traces").iterdir()} == kept
    assert (copy / "runs" / "lqi.csv").stat().st_mtime_ns == lqi_csv and (copy / "report.html").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("card_profile", ["lab", "no-profile"])
def test_the_loop_on_an_aero1_card_and_on_one_that_is_no_profile(tmp_path, card_profile):
    if card_profile == "no-profile":
        another_aero(Jy=0.95, Dy=1.2, Kyp=1.1, friction=0.8, thrust_lag=0.03).save(tmp_path / "aero.json")
        card_profile = str(tmp_path / "aero.json")
    out = tmp_path / "loop"
    assert _loop(out, card_profile) == 0
    report = json.loads((out / "report.json").read_text())
    for r in report["device_runs"]:
        assert _true_lab_square(out / "runs", r["name"])["passed"], r


def test_a_failed_wiring_check_stops_the_loop_before_anything_moves(tmp_path, capsys):
    wiring = tmp_path / "wiring.json"
    HardwareConfig(motor_signs=(1.0, 1.0)).save(wiring)  # one motor reversed: the check finds it
    out = tmp_path / "loop"
    code = _loop(out, "aero2", "--card-wiring", str(wiring), "--card-logs")
    err = capsys.readouterr().err
    assert code == 1
    assert "check failed: the wiring check found a fault" in err and "what to do:" in err and "--resume" in err
    state = json.loads((out / "autotune.json").read_text())
    assert not state["stages"].get("check", {}).get("done")
    assert not (out / "aero.json").exists() and not (out / "profile.json").exists() and not (out / "traces").exists()
    rec = json.loads((out / "card" / "check.json").read_text())
    assert_safe(rec)
    assert max(abs(v) for v in rec["samples"]["voltage"]) <= 3.0 + 1e-9  # no more than the check's pulses


def test_the_training_starts_from_the_nearer_aeros_agent():
    assert training_plan(get_profile("aero2").nominal)["init"] == "pretrained-aero2"
    assert training_plan(get_profile("lab").nominal) == {
        "engine": "sb3",
        "algo": "sac",
        "init": "pretrained",
        "nearer": "lab",
    }
    assert training_plan(get_profile("lab").nominal, "jax")["engine"] == "jax"
    with pytest.raises(ValueError, match="--engine jax has no recipe for an Aero with a 0.16 s rotor lag"):
        training_plan(get_profile("aero2").nominal, "jax")


@pytest.mark.parametrize(
    "words, message",
    [
        (["--hardware", "--simulated-card"], "give --out DIR"),
        (["--out", "X"], "autotune runs on a device: add --hardware"),
        (["--resume", "X", "--hardware"], "--resume DIR takes the loop's settings from DIR; leave out --hardware"),
        (["--out", "X", "--hardware", "--card-logs"], "--card-logs keeps a simulated card's record"),
        (["--resume", "nowhere"], "--resume nowhere: no autotune.json there"),
    ],
)
def test_bad_autotune_arguments_fail_in_one_line(tmp_path, capsys, monkeypatch, words, message):
    monkeypatch.chdir(tmp_path)
    assert main(["autotune", *words]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_autotune_refuses_a_folder_that_is_not_empty(tmp_path, capsys):
    (tmp_path / "loop").mkdir()
    (tmp_path / "loop" / "thesis.tex").write_text("mine")
    assert _loop(tmp_path / "loop", "aero2") == 2
    assert "is not an empty folder" in capsys.readouterr().err
    assert (tmp_path / "loop" / "thesis.tex").read_text() == "mine"


def _resume_in_real_time(folder: Path) -> None:
    """Take the virtual clock out of a kept loop's settings, so that a subprocess runs it in real time."""
    state = json.loads((folder / "autotune.json").read_text())
    state["settings"]["card"] = [w for w in state["settings"]["card"] if w != "--virtual-clock"]
    state["settings"]["card_logs"] = True
    (folder / "autotune.json").write_text(json.dumps(state))


@pytest.mark.parametrize(
    "stage, wait_for",
    [
        ("check", "pulses of +3 V"),
        ("identify", "recording probe"),
        ("train", "$ halfquad train"),
        ("device", "episode started"),
    ],
)
def test_ctrl_c_in_a_hardware_stage_leaves_the_card_safe_and_the_stage_to_do(aero2_loop, tmp_path, stage, wait_for):
    out, _ = aero2_loop
    copy = tmp_path / "loop"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("report.*"))
    state = json.loads((copy / "autotune.json").read_text())
    first = STAGES.index(stage)
    state["stages"] = {s: v for s, v in state["stages"].items() if STAGES.index(s) < first}
    (copy / "autotune.json").write_text(json.dumps(state))
    for s in STAGES[first:]:  # what the interrupted stage writes must be its own (the card logs above all)
        for name in {"check": ["aero.json", "check.json"], "train": ["train"], "device": ["runs"]}.get(s, []):
            path = copy / name
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
    _resume_in_real_time(copy)
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, "autotune", "--resume", str(copy)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        seen = []
        while True:
            line = proc.stdout.readline()
            assert line, "".join(seen) + proc.stderr.read()
            seen.append(line)
            if wait_for in line:
                break
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out_text, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    kept = json.loads((copy / "autotune.json").read_text())
    assert not kept["stages"][stage].get("done") and kept["stages"][stage]["seconds_before_stop"] > 0
    logs = {"check": copy / "card" / "check.json", "identify": copy / "card" / "identify.json"}
    logs["device"] = copy / "runs" / "lqi.card.json"
    if stage in logs:  # the card's own record: 0 V, amplifiers off, watchdog stopped, closed
        assert_safe(json.loads(logs[stage].read_text()))
    assert f"interrupted in '{stage}'" in out_text and f"--resume {copy}" in out_text


def test_an_engine_that_cannot_train_this_aero_stops_the_loop_at_train_and_resume_can_change_it(
    aero2_loop, tmp_path, capsys
):
    out, _ = aero2_loop
    copy = tmp_path / "loop"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("train", "runs", "sim", "report.*"))
    state = json.loads((copy / "autotune.json").read_text())
    state["stages"] = {s: v for s, v in state["stages"].items() if STAGES.index(s) < STAGES.index("train")}
    state["settings"]["engine"] = "jax"
    (copy / "autotune.json").write_text(json.dumps(state))
    assert main(["autotune", "--resume", str(copy)]) == 2
    err = capsys.readouterr().err
    assert "train failed: --engine jax has no recipe for an Aero with a 0.16 s rotor lag" in err
    assert "add --engine auto to the --resume below" in err
    assert main(["autotune", "--resume", str(copy), "--engine", "auto"]) == 0
    kept = json.loads((copy / "autotune.json").read_text())
    assert kept["settings"]["engine"] == "auto" and kept["stages"]["train"]["init"] == "pretrained-aero2"
    assert all(kept["stages"][s]["done"] for s in STAGES)


def test_a_kept_loop_that_is_no_loop_fails_in_one_line(tmp_path, capsys):
    (tmp_path / "loop").mkdir()
    (tmp_path / "loop" / "autotune.json").write_text("{not json")
    assert main(["autotune", "--resume", str(tmp_path / "loop")]) == 2
    err = capsys.readouterr().err
    assert "autotune.json is not valid JSON" in err and err.count("\n") == 1
    (tmp_path / "loop" / "autotune.json").write_text('{"version": 7}')
    assert main(["autotune", "--resume", str(tmp_path / "loop")]) == 2
    assert "is no loop of version 1 (version 7)" in capsys.readouterr().err


def test_identification_starts_from_the_checked_device_s_profile(tmp_path):
    """The checked config (``aero.json``, as ``halfquad check`` writes it) names the card: an Aero 1's loop
    identifies from ``lab``, an Aero 2's from ``aero2``; a profile given by the user wins."""
    from agents.autotune.loop import Autotune
    from halfquad_gym.hardware.config import CARDS

    for name, base in (("aero1", "lab"), ("aero2", "aero2")):
        loop = Autotune.start(tmp_path / name, {})
        HardwareConfig(card=CARDS[name].card_type).save(loop.path("aero.json"))
        assert loop._base_profile() == base
    given = Autotune.start(tmp_path / "given", {"profile": "randomized"})
    assert given._base_profile() == "randomized"
