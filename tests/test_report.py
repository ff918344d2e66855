"""``halfquad report``: seeds aggregated with the IQM and a scipy bootstrap interval."""

import json

import numpy as np
import pytest
from scipy import stats

from agents.cli import main
from agents.commands.report import aggregate, iqm


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    for seed in (0, 1, 2):
        assert (
            main(
                [
                    "train",
                    "--learners",
                    "1",
                    "--timesteps",
                    "256",
                    "--n-envs",
                    "2",
                    "--eval-freq",
                    "128",
                    "--checkpoint-freq",
                    "0",
                    "--seed",
                    str(seed),
                    "--out",
                    str(out),
                    "--no-progress",
                ]
            )
            == 0
        )
    return sorted(str(p) for p in out.iterdir())


def test_iqm_is_the_interquartile_mean():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0])
    assert iqm(x) == pytest.approx(np.mean([2.0, 3.0, 4.0, 5.0]))  # the middle half: outliers out


def test_report_aggregates_the_seeds(runs, tmp_path, capsys):
    assert main(["report", *runs, "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "| sac | lab | 3 |" in out
    assert "stopped at spec, per seed" in out and "| -, -, - (0/3) |" in out  # 256 steps: none stopped
    data = json.loads((tmp_path / "rep" / "report.json").read_text())
    per_run = data["runs"]
    assert sorted(r["seed"] for r in per_run) == [0, 1, 2]
    for r in per_run:  # each run re-scored: the pass count is its scorecard's
        card = json.loads((__import__("pathlib").Path(r["run_dir"]) / "scorecard.json").read_text())
        assert r["passed"] == card["summary"]["passed"] and r["mean_iae"] == pytest.approx(card["summary"]["mean_iae"])
    (row,) = data["aggregate"]
    iae = np.array([r["mean_iae"] for r in sorted(per_run, key=lambda r: r["seed"])])
    assert row["iqm_iae"] == pytest.approx(stats.trim_mean(iae, 0.25))
    lo, hi = row["iqm_iae_ci95"]
    assert lo <= row["iqm_iae"] <= hi and iae.min() - 1e-12 <= lo and hi <= iae.max() + 1e-12
    assert (tmp_path / "rep" / "report.png").stat().st_size > 5000


def test_aggregate_separates_algorithms():
    from agents.commands.report import RunResult

    rs = [RunResult("a", "sac", s, "lab", 7, 7, 0.6 + 0.01 * s, 20.0 + s, 30000.0) for s in range(5)]
    rs += [RunResult("b", "td3", s, "lab", 4, 7, 0.9, float("nan"), float("nan")) for s in range(2)]
    rows = aggregate(rs)
    assert [r["algo"] for r in rows] == ["sac", "td3"]
    assert rows[0]["all_pass"] == 5 and rows[0]["reached_spec"] == 5 and rows[0]["iqm_time_to_spec_s"] == 22.0
    assert rows[1]["all_pass"] == 0 and rows[1]["reached_spec"] == 0 and np.isnan(rows[1]["iqm_time_to_spec_s"])
    assert rows[1]["iqm_iae_ci95"] == [0.9, 0.9]  # identical seeds: no spread


def test_report_scores_the_final_model_the_last_evaluations_and_the_profile(runs, tmp_path, capsys):
    from agents.commands.report import LAST_K, performance_profile

    assert main(["report", *runs, "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "final model: tests passed per seed" in out and f"last {LAST_K} evaluations" in out
    data = json.loads((tmp_path / "rep" / "report.json").read_text())
    for r in data["runs"]:
        evals = json.loads((__import__("pathlib").Path(r["run_dir"]) / "evaluations.json").read_text())
        assert r["last_k_passed"] == pytest.approx(np.mean([e["passed"] for e in evals[-LAST_K:]]))
        assert [list(c) for c in r["curve"]] == [[e["timesteps"], e["passed"]] for e in evals]
    (row,) = data["aggregate"]
    assert row["final_profile"] == performance_profile(row["final_passed"], 7)
    assert (tmp_path / "rep" / "curves.png").stat().st_size > 5000


def test_performance_profile_and_stable_spec():
    from agents.commands.report import performance_profile, stable_from

    assert performance_profile([7, 7, 5, 0], 7) == [1.0, 0.75, 0.75, 0.75, 0.75, 0.75, 0.5, 0.5]
    evals = [{"passed": p, "tests": 7, "timesteps": 1000 * i} for i, p in enumerate([7, 7, 7, 7, 7, 6, 7, 7, 7, 7, 7])]
    assert stable_from(evals)["timesteps"] == 10000  # five in a row at 7/7, to the end: from the 11th on
    assert stable_from(evals[:-1]) is None  # the last five are not all at spec... four, then the end


def test_a_report_of_runs_without_evaluations_says_so():
    """Runs with ``--eval-freq 0`` have no last evaluations: the table says "no evaluations",
    not "- (nan)"."""
    from agents.commands.report import RunResult, to_markdown

    rows = aggregate([RunResult("a", "sac", s, "lab", 7, 7, 0.6, float("nan"), float("nan")) for s in range(2)])
    text = to_markdown(rows)
    assert "(nan)" not in text and "nan" not in text.split("mean pass count")[1]
    assert "(no evaluations)" in text


def test_the_curves_of_runs_without_evaluations_are_drawn_without_a_warning(tmp_path):
    """No curve to draw (``--eval-freq 0``): the panel says so, and matplotlib is not asked for a
    legend of nothing (its "No artists with labels" warning)."""
    import warnings

    from agents.commands.report import RunResult, plot_curves

    runs = [RunResult("a", "sac", s, "lab", 7, 7, 0.6, float("nan"), float("nan")) for s in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plot_curves(runs, tmp_path / "curves.png")
    assert (tmp_path / "curves.png").stat().st_size > 5000
