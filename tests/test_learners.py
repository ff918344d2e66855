"""Several learners for one run (agents.training.learners, agents.training.sb3.train_learners): their seeds, the
choice on validation alone whatever the order the evaluations arrive in, and a run of two through the CLI."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main as cli
from agents.training.config import LEARNERS, TrainConfig
from agents.training.evaluations import StopRule, selection_score
from agents.training.learners import (
    LearnerFailed,
    choose_learner,
    describe_learners,
    learner_log,
    learner_seed,
    learners_of,
)

RULE = StopRule(3, 46 / 52)


def _history(passed: list[int], rule: StopRule = RULE) -> list[dict]:
    """Evaluations every 5000 steps passing ``passed[i]`` of 52 validation tests, the stop marked as the log does."""
    out: list[dict] = []
    for i, p in enumerate(passed):
        entry = {
            "timesteps": 5000 * (i + 1),
            "passed": 7,
            "validation": {"passed": p, "tests": 52, "mean_iae": 1.0 - 0.01 * i},
        }
        out.append(entry)
        if rule.reached(out):
            entry["stopped"] = "at spec"
            break
    return out


def test_learner_one_is_the_seed_itself_and_the_others_are_distinct_and_reproducible():
    assert learner_seed(0, 1) == 0 and learner_seed(7, 1) == 7
    seeds = {learner_seed(s, k) for s in range(50) for k in (2, 3)}
    assert len(seeds) == 100 and not seeds & set(range(50))  # no collision with the plain seeds or each other
    assert learner_seed(0, 2) == int(np.random.SeedSequence([0, 1]).generate_state(1)[0])  # the documented rule
    assert all(0 <= s < 2**32 for s in seeds)  # a seed that SB3 and numpy take
    with pytest.raises(ValueError, match="count from 1"):
        learner_seed(0, 0)


def test_the_first_learner_to_stop_is_kept_once_the_others_have_passed_its_evaluation():
    late = _history([40, 46, 47, 48])  # stops at its 4th evaluation
    early = _history([46, 47, 48])  # stops at its 3rd
    assert "stopped" in late[-1] and "stopped" in early[-1]
    # the later learner has not yet reached the evaluation where the earlier one stopped: undecided
    assert choose_learner([late[:2], early], [False, True]) is None
    choice = choose_learner([late[:3], early], [False, True])
    assert choice is not None and choice.index == 1 and "(evaluation 3, 15000 steps)" in choice.reason
    # a stop at the same evaluation: the lower learner
    assert choose_learner([early, early], [True, True]).index == 0


def test_the_choice_is_the_same_whichever_learner_runs_ahead():
    """The decision reads evaluation counts, never the clock: every interleaving of two runs' evaluations that
    ends in a decision decides the same learner as the complete histories do."""
    runs = {
        "a": _history([10, 30, 46, 20, 46, 47, 48]),
        "b": _history([40, 46, 47, 44, 46, 46, 46]),
        "c": _history([0, 1, 2, 3, 4, 5, 6]),
        "d": _history([46, 46, 45, 46, 46, 46]),
    }
    for x, y in itertools.permutations(runs, 2):
        full = choose_learner([runs[x], runs[y]], [True, True])
        assert full is not None
        for i, j in itertools.product(range(len(runs[x]) + 1), range(len(runs[y]) + 1)):
            fin = [i == len(runs[x]), j == len(runs[y])]
            got = choose_learner([runs[x][:i], runs[y][:j]], fin)
            assert got is None or got == full, (x, y, i, j)


def test_where_none_stops_the_best_last_evaluation_on_validation_is_kept():
    a, b = _history([10, 20, 30]), _history([10, 44, 30])
    assert choose_learner([a, b], [True, False]) is None  # b may still stop
    choice = choose_learner([a, b], [True, True])
    assert choice.index == 0 and "best last evaluation" in choice.reason  # b's 44 was not its last
    assert selection_score(a[-1]) == selection_score(b[-1]) or choice.index == 0
    assert choose_learner([b, b], [True, True]).index == 0  # a tie: the lower learner
    with pytest.raises(ValueError, match="one finished flag per learner"):
        choose_learner([a], [True, True])


def test_the_main_job_trains_two_learners_and_a_config_one():
    assert LEARNERS == 2 and TrainConfig().learners == 1
    old = {k: v for k, v in TrainConfig().__dict__.items() if k != "learners"}
    old["version"] = 11
    assert TrainConfig(**old).learners == 1


def test_two_learners_through_the_cli_keep_one_and_say_which(tmp_path, capsys):
    args = [
        "train",
        "--timesteps",
        "512",
        "--n-envs",
        "2",
        "--eval-freq",
        "256",
        "--checkpoint-freq",
        "0",
        "--validation-plants",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    assert cli(args) == 0
    out = capsys.readouterr()
    (run,) = tmp_path.iterdir()
    record = learners_of(run)
    assert record is not None and [e["seed"] for e in record["learners"]] == [0, learner_seed(0, 2)]
    assert describe_learners(record) in out.out
    assert "[learner 1    256 steps," in out.err and "[learner 2    512 steps," in out.err
    histories = [json.loads((run / e["run_dir"] / "evaluations.json").read_text()) for e in record["learners"]]
    choice = choose_learner(histories, [True, True])
    assert choice.index + 1 == record["kept"] and choice.reason == record["reason"]
    kept = run / f"learner-{record['kept']}"
    for name in ("model.zip", "best_model.zip", "evaluations.json"):
        assert (run / name).read_bytes() == (kept / name).read_bytes()
    assert TrainConfig.load(run / "config.yaml").learners == 2
    assert TrainConfig.load(kept / "config.yaml").seed == record["learners"][record["kept"] - 1]["seed"]
    assert (run / "scorecard.json").exists() and (run / "learner-1.log").exists()
    # a run of several learners is resumed through one of them, which is a run of its own
    assert cli(["train", "--resume", str(run), "--timesteps", "768", "--no-progress"]) == 2
    assert "resume one of them" in capsys.readouterr().err


def test_the_jax_engine_names_what_it_takes_instead_of_learners(capsys):
    assert cli(["train", "--engine", "jax", "--learners", "2"]) == 2
    err = capsys.readouterr().err
    assert "--learners 2 is for --engine sb3" in err and "--seeds" in err


def test_hyperparameters_that_sb3_refuses_fail_before_any_learner_starts(tmp_path, capsys):
    args = ["train", "--timesteps", "512", "--set", "learning_rate=-1", "--no-progress", "--out", str(tmp_path)]
    assert cli(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sac rejects the hyperparameters" in err[0] and not any(tmp_path.iterdir())


def test_a_learner_that_failed_is_named_with_its_last_line_and_its_log(tmp_path):
    log = learner_log(tmp_path / "learner-2")
    assert log == tmp_path / "learner-2.log"
    log.write_text("training sac ...\nTraceback (most recent call last):\n  ...\nMemoryError: out of memory\n\n")
    text = str(LearnerFailed(2, 123, 1, log))
    assert text == f"learner 2 (seed 123) failed (exit code 1): MemoryError: out of memory (its output: {log})"
    assert "no output" in str(LearnerFailed(1, 0, -9, tmp_path / "missing.log"))


def test_the_report_groups_runs_of_several_learners_apart():
    from agents.commands.report import run_label

    assert run_label(TrainConfig()) == "sac" and run_label(TrainConfig(learners=2)) == "sac (2 learners)"
    assert run_label(TrainConfig(algo="ppo", engine="jax")) == "ppo (jax)"


def test_ctrl_c_saves_every_learner_and_each_resumes_as_a_run_of_its_own(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from stable_baselines3 import SAC

    root = Path(__file__).resolve().parents[1]
    cmd = [
        sys.executable,
        "train.py",
        "--timesteps",
        "200000",
        "--n-envs",
        "2",
        "--eval-freq",
        "0",
        "--checkpoint-freq",
        "0",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    cmd += ["--set", "learning_starts=100"]
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 180
        while time.time() < deadline:  # until both learners are in their training loops
            started = list(tmp_path.glob("*/learner-*/tb/**/events.out.tfevents.*"))
            if len({p.relative_to(tmp_path).parts[1] for p in started}) == 2:
                break
            time.sleep(0.2)
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)  # what Ctrl-C sends the command
        _, err = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "every learner saved its model" in err
    (run,) = tmp_path.iterdir()
    for k in (1, 2):
        learner = run / f"learner-{k}"
        assert 0 < SAC.load(learner / "model.zip").num_timesteps < 200000
        assert (learner / "replay_buffer.pkl").exists() and "interrupted at" in (run / f"learner-{k}.log").read_text()
    assert not (run / "model.zip").exists() and not (run / "learners.json").exists()  # nothing was kept
    steps = SAC.load(run / "learner-2" / "model.zip").num_timesteps
    out = subprocess.run(
        [
            sys.executable,
            "train.py",
            "--resume",
            str(run / "learner-2"),
            "--timesteps",
            str(steps + 300),
            "--no-progress",
        ],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert TrainConfig.load(run / "learner-2" / "config.yaml").seed == learner_seed(0, 2)
