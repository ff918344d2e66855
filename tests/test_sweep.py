"""``halfquad sweep`` on the local Ray: two trials of a few hundred steps, the tables, resume."""

import json
import sys

import pytest

from agents.commands.sweep import RAY_INSTALL, parse_search


def test_sweep_reads_seeds_as_train_does_and_parses_search(capsys):
    from agents.cli import build_parser

    assert build_parser().parse_args(["sweep", "--seeds", "0-1,7", "--out", "s"]).seeds == [0, 1, 7]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "--seeds", "4-0", "--out", "s"])
    assert "argument --seeds: the range '4-0' runs backwards" in capsys.readouterr().err
    s = parse_search(["learning_rate=loguniform:1e-4:3e-3", "batch_size=choice:64,128"])
    assert s == {"learning_rate": ("loguniform", [1e-4, 3e-3]), "batch_size": ("choice", [64, 128])}
    with pytest.raises(ValueError, match="expected KEY=DIST:ARGS"):
        parse_search(["learning_rate=normal:0:1"])
    with pytest.raises(ValueError, match="LOW < HIGH"):
        parse_search(["tau=uniform:0.5:0.1"])


def test_sweep_without_ray_says_how_to_install(monkeypatch, tmp_path, capsys):
    from agents.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)
    assert main(["sweep", "--out", str(tmp_path / "s")]) == 2
    assert RAY_INSTALL in capsys.readouterr().err


def test_unknown_search_key_fails_before_ray(tmp_path, capsys):
    from agents.cli import main

    assert main(["sweep", "--search", "bogus=uniform:0:1", "--out", str(tmp_path / "s")]) == 2
    assert "unknown sac hyperparameter(s) ['bogus']" in capsys.readouterr().err


def test_two_trial_sweep_on_local_ray(tmp_path, capsys):
    pytest.importorskip("ray", reason="ray is the sweep extra (in dev)")
    from agents.cli import main
    from agents.training.config import load_hyperparams
    from agents.training.evaluations import selection_score

    out = tmp_path / "sweep"
    args = ["sweep", "--algos", "sac", "--seeds", "0-1", "--timesteps", "512", "--eval-freq", "256", "--out", str(out)]
    assert main(args) == 0
    trials = (out / "trials.md").read_text().splitlines()
    assert len(trials) == 2 + 2 and all("| sac |" in row for row in trials[2:])
    agg = json.loads((out / "report.json").read_text())["aggregate"]
    assert [(a["algo"], a["seeds"]) for a in agg] == [("sac", [0, 1])]
    runs = json.loads((out / "report.json").read_text())["runs"]
    head = [c.strip() for c in trials[0].strip("|").split("|")]
    rows = {
        int(row.split("|")[2]): dict(zip(head, (c.strip() for c in row.strip("|").split("|")), strict=True))
        for row in trials[2:]
    }
    for r in runs:  # each trial is a full run directory, with the evaluations Tune saw
        evals = json.loads((__import__("pathlib").Path(r["run_dir"]) / "evaluations.json").read_text())
        assert [e["timesteps"] for e in evals] == [256, 512]
        # trials.md: the best evaluation (what best_model.zip holds, as train ranks them) and the last
        best = max(evals, key=selection_score)
        row = rows[r["seed"]]
        assert int(row["best passed"]) == best["passed"] and int(row["best at steps"]) == best["timesteps"]
        assert float(row["best mean_iae"]) == pytest.approx(best["mean_iae"], rel=1e-12)
        assert int(row["last passed"]) == evals[-1]["passed"] and int(row["steps"]) == 512
    hp = load_hyperparams("sac", out / "best_hyperparams.yml")  # what train.py --hyperparams reads
    assert hp == load_hyperparams("sac")  # no --search: the file's own values
    capsys.readouterr()
    assert main(args) == 0  # again: Tuner.restore picks the experiment up instead of starting over
    assert "resuming the interrupted sweep" in capsys.readouterr().out
