"""The training core that both engines share (agents.training): the grammar of --set and --seeds, the
algorithm table, the evaluation bookkeeping and the stop at spec, through both engines."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents.cli import main as cli
from agents.training import ALGORITHMS, ALGOS, EvaluationLog, StopRule, apply_overrides, parse_seeds, parse_value
from agents.training.config import TrainConfig, load_hyperparams
from agents.training.evaluations import STOP_AFTER, STOP_SHARE, selection_score, stop_of

ROOT = Path(__file__).resolve().parents[1]


def test_seeds_take_ranges_lists_and_mixes_in_the_order_given():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("3,7") == [3, 7] and parse_seeds("5") == [5]
    assert parse_seeds("0-1,3") == [0, 1, 3] and parse_seeds("9, 2-3") == [9, 2, 3]
    for bad, needle in [
        ("a-b", "takes A-B"),
        ("", "takes A-B"),
        ("-3", "takes A-B"),
        ("1,,2", "takes A-B"),
        ("4-2", "runs backwards"),
        ("1,1", "more than once"),
        ("0-2,1", "more than once"),
        (str(2**32), r"\[0, 2\*\*32\)"),
    ]:
        with pytest.raises(ValueError, match=needle):
            parse_seeds(bad)


def test_set_values_are_yaml_with_numbers_where_yaml_1_1_reads_text():
    # YAML 1.1 (PyYAML) reads 3e-4 as the string '3e-4': the JAX engine used to pass it on as text
    assert yaml.safe_load("3e-4") == "3e-4"
    assert parse_value("3e-4") == 3e-4 and isinstance(parse_value("3e-4"), float)
    assert parse_value("1E5") == 1e5 and parse_value("256") == 256 and isinstance(parse_value("256"), int)
    assert parse_value("true") is True and parse_value("[64, 64]") == [64, 64] and parse_value("auto") == "auto"
    assert parse_value("{net_arch: [32, 32]}") == {"net_arch": [32, 32]} and parse_value("lin_0.001") == "lin_0.001"
    hp = apply_overrides({"learning_rate": 0.001, "gamma": 0.98}, ["learning_rate=3e-4", " batch_size = 64"])
    assert hp == {"learning_rate": 3e-4, "gamma": 0.98, "batch_size": 64}
    with pytest.raises(ValueError, match="--set takes KEY=VALUE, e.g. learning_rate=3e-4; got 'gamma'"):
        apply_overrides({}, ["gamma"])
    with pytest.raises(ValueError, match="looks like code"):
        apply_overrides({}, ["learning_rate=math.exp(-8)"])


def test_both_engines_read_set_the_same_way():
    from agents.training.jax_recipe import load_jax_hyperparams

    for algo in ALGOS:
        assert load_hyperparams(algo, overrides=["learning_rate=3e-4"])["learning_rate"] == 3e-4
        assert load_jax_hyperparams(algo, ["learning_rate=3e-4"])["learning_rate"] == 3e-4


def test_the_algorithm_table_names_each_engine_s_class():
    import rejax
    import stable_baselines3
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    assert ALGOS == ("sac", "td3", "ppo")
    for a in ALGORITHMS.values():
        assert a.sb3_class() is getattr(stable_baselines3, a.name.upper())
        assert a.rejax_class() is getattr(rejax, a.name.upper())
        assert a.off_policy == issubclass(a.sb3_class(), OffPolicyAlgorithm)
    with pytest.raises(ValueError, match=r"unknown algorithm 'a2c'; valid: \['sac', 'td3', 'ppo'\]"):
        load_hyperparams("a2c")


def _entry(passed, tests=52, steps=0, iae=1.0):
    return {
        "timesteps": steps,
        "wall_s": steps / 1000,
        "passed": 0,
        "tests": 7,
        "mean_iae": iae,
        "lab_square": {"peak_time_s": 1.0, "overshoot_pct": 0.0, "steady_state_error_deg": 0.5},
        "validation": {"suite": "validation", "passed": passed, "tests": tests, "mean_iae": iae},
    }


def test_the_stop_rule_counts_evaluations_in_a_row_at_the_share():
    rule = StopRule(after=3, share=0.75)  # at spec: at least 39 of 52
    assert rule.at_spec(_entry(39)) and not rule.at_spec(_entry(38))
    assert StopRule(1, 1.0).at_spec(_entry(52)) and not StopRule(1, 1.0).at_spec(_entry(51))
    hist = [_entry(p) for p in (40, 45, 30, 39, 50)]
    assert rule.streak(hist) == 2 and not rule.reached(hist)
    assert rule.reached([*hist, _entry(41)]) and not rule.reached([*hist, _entry(10)])
    assert rule.one_short(hist) and not rule.one_short([*hist, _entry(10)]) and not StopRule(0).one_short(hist)
    assert not StopRule(0, 0.75).reached([_entry(52)] * 10)  # off
    assert "off" in StopRule(0).describe() and rule.describe() == "3 in a row at >= 75% on validation"
    assert rule.describe(52) == "3 in a row at >= 39 of 52 on validation" and rule.needed(7) == 6
    for bad in ({"after": -1}, {"after": 1.5}, {"share": 0.0}, {"share": 1.5}, {"share": True}):
        with pytest.raises(ValueError, match="stop_after|stop_share"):
            StopRule(**bad)
    assert (STOP_AFTER, STOP_SHARE) == (TrainConfig().stop_after, TrainConfig().stop_share)


def test_the_log_keeps_the_file_the_best_and_the_stop(tmp_path, capsys):
    cfg = TrainConfig(stop_after=2, stop_share=0.75)
    log = EvaluationLog(cfg, tmp_path, 0.0)
    seen = [
        log.record(_entry(p, steps=1000 * (i + 1), iae=iae))
        for i, (p, iae) in enumerate([(30, 2.0), (40, 1.0), (38, 0.5), (40, 0.9), (45, 1.5)])
    ]
    assert [better for _, better in seen] == [True, True, False, True, True]
    assert [e["at_spec"] for e, _ in seen] == [False, True, False, True, True]
    assert log.stopped and "stopped" in seen[-1][0] and not any("stopped" in e for e, _ in seen[:-1])
    on_disk = json.loads((tmp_path / "evaluations.json").read_text())
    assert on_disk == [e for e, _ in seen]
    assert stop_of(tmp_path) == {"timesteps": 5000, "wall_s": 5.0, "reason": seen[-1][0]["stopped"]}
    assert "stopped at 5000 steps, at spec, 2 in a row at >= 39 of 52 on validation" in capsys.readouterr().err
    again = EvaluationLog(cfg, tmp_path, 0.0)  # a resumed run: the same history and best, not yet stopped
    assert again.history == on_disk and again.best == max(map(selection_score, on_disk)) and not again.stopped
    assert stop_of(tmp_path / "nowhere") is None


def test_old_configs_trained_to_their_budget(tmp_path):
    data = {k: v for k, v in TrainConfig().__dict__.items() if k not in ("stop_after", "stop_share")}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({**data, "version": 10}))
    cfg = TrainConfig.load(tmp_path / "config.yaml")
    assert (cfg.stop_after, cfg.learners, cfg.version) == (0, 1, 13)


def _cli(*args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600
    )


def test_the_jax_engine_takes_a_learning_rate_in_e_notation(tmp_path):
    pytest.importorskip("rejax")
    r = _cli(
        "train",
        "--engine",
        "jax",
        "--set",
        "learning_rate=3e-4",
        "--timesteps",
        "8192",
        "--eval-freq",
        "8192",
        "--out",
        str(tmp_path / "runs"),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (d,) = (tmp_path / "runs").iterdir()
    assert TrainConfig.load(d / "config.yaml").hyperparams["learning_rate"] == 3e-4


@pytest.mark.parametrize("engine", ["sb3", "jax"])
def test_seeds_mixing_a_range_and_a_list_make_one_run_each_on_both_engines(tmp_path, engine):
    if engine == "jax":
        pytest.importorskip("rejax")
        steps = ["--timesteps", "8192", "--eval-freq", "8192"]
    else:
        steps = ["--timesteps", "256", "--n-envs", "2", "--eval-freq", "128", "--checkpoint-freq", "0"]
    r = _cli(
        "train",
        "--engine",
        engine,
        "--seeds",
        "0-1,3",
        *steps,
        "--no-progress",
        "--out",
        str(tmp_path / "r"),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    dirs = sorted((tmp_path / "r").iterdir())
    assert sorted(TrainConfig.load(d / "config.yaml").seed for d in dirs) == [0, 1, 3]
    for d in dirs:
        assert TrainConfig.load(d / "config.yaml").engine == engine
        assert json.loads((d / "scorecard_final.json").read_text())["summary"]["tests"] == 7
    r = _cli("train", "--engine", engine, "--seeds", "0-1,1", "--out", str(tmp_path / "bad"), cwd=tmp_path)
    assert r.returncode == 2 and "--seeds names [1] more than once" in r.stderr and not (tmp_path / "bad").exists()


def test_sb3_stops_at_spec_and_hands_back_the_model_it_scored_last(tmp_path, capsys):
    """From the shipped agent (at spec) with learning not yet started, every evaluation is at spec: the run
    stops at its third, and its final model is that evaluation's."""
    out = tmp_path / "runs"
    args = [
        "train",
        "--learners",
        "1",
        "--init",
        "pretrained",
        "--timesteps",
        "20000",
        "--eval-freq",
        "500",
        "--checkpoint-freq",
        "0",
        "--set",
        "learning_starts=19000",
        "--stop-after",
        "3",
        "--stop-share",
        "0.5",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert cli(args) == 0
    (d,) = out.iterdir()
    evals = json.loads((d / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals] == [500, 1000, 1500] and all(e["at_spec"] for e in evals)
    assert evals[-1]["stopped"] == "at spec, 3 in a row at >= 26 of 52 on validation"
    final = json.loads((d / "scorecard_final.json").read_text())["summary"]
    assert (final["passed"], final["mean_iae"]) == (evals[-1]["passed"], pytest.approx(evals[-1]["mean_iae"], rel=1e-9))
    text = capsys.readouterr().out
    assert "final model, stopped at spec, 1500 steps" in text and "training stopped at 1500 steps" in text
    assert cli(["report", str(d)]) == 0
    assert "| 1.5k (1/1) |" in capsys.readouterr().out
    # resumed, the run keeps its rule (and stops again at its next evaluation at spec); --no-stop trains it on
    assert cli(["train", "--resume", str(d), "--timesteps", "2500"]) == 0
    evals = json.loads((d / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals][3:] == [2000] and "stopped" in evals[-1]
    assert cli(["train", "--resume", str(d), "--timesteps", "3000", "--no-stop"]) == 0
    evals = json.loads((d / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals][4:] == [2500, 3000] and "stopped" not in evals[-1]
    assert TrainConfig.load(d / "config.yaml").stop_after == 0
    assert cli(["train", "--resume", str(d), "--seed", "0"]) == 2  # a 0 is a given flag too
    assert "--seed cannot change it" in capsys.readouterr().err
    # --no-stop trains to the budget
    plain = [
        "train",
        "--learners",
        "1",
        "--init",
        "pretrained",
        "--timesteps",
        "2000",
        "--eval-freq",
        "500",
        "--checkpoint-freq",
        "0",
        "--set",
        "learning_starts=19000",
        "--no-progress",
        "--out",
        str(tmp_path / "all"),
    ]
    assert cli([*plain, "--no-stop", "--stop-after", "3"]) == 2
    assert "give --no-stop or --stop-after 3, not both" in capsys.readouterr().err
    assert cli([*plain, "--no-stop"]) == 0
    (d,) = (tmp_path / "all").iterdir()
    assert len(json.loads((d / "evaluations.json").read_text())) == 4 and stop_of(d) is None
    assert TrainConfig.load(d / "config.yaml").stop_after == 0


def test_the_jax_engine_stops_each_seed_at_spec_and_keeps_its_model(tmp_path, monkeypatch):
    """Every evaluation taken as at spec: each seed stops at its second, the program stops calling chunks, and
    each seed's final model is the one it scored last."""
    pytest.importorskip("rejax")
    import numpy as np

    from agents.policies.mlp import load_mlp
    from agents.training import evaluations
    from agents.training.jax_engine import train_jax
    from agents.training.jax_recipe import load_jax_hyperparams

    monkeypatch.setattr(evaluations.StopRule, "at_spec", lambda self, entry: True)
    hp = {**load_jax_hyperparams("ppo"), "n_timesteps": 8192 * 4, "eval_freq": 8192}
    cfg = TrainConfig(
        algo="ppo", engine="jax", stop_after=2, hyperparams=hp, out=str(tmp_path), n_envs=32, eval_freq=8192
    )
    dirs = train_jax(cfg, [0, 1], baselines=False)
    for d in dirs:
        evals = json.loads((d / "evaluations.json").read_text())
        assert [e["timesteps"] for e in evals] == [8192, 16384] and "stopped" in evals[-1]
        final = load_mlp(d / "model.npz")
        obs = np.random.default_rng(0).uniform(-1, 1, (16, 5)).astype(np.float32)
        assert final.predict(obs)[0].shape == (16, 1)
        assert json.loads((d / "scorecard_final.json").read_text())["summary"]["passed"] == evals[-1]["passed"]


def test_each_algorithms_facts_are_its_classes_own():
    """The algorithm table holds what the engines do differently: each fact agrees with the class it names."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    for name, a in ALGORITHMS.items():
        assert a.name == name and a.actor in ("gaussian", "squashed", "deterministic")
        assert a.off_policy == issubclass(a.sb3_class(), OffPolicyAlgorithm), name
        assert (a.actor == "gaussian") == (not a.off_policy)  # PPO's Gaussian; SAC's tanh; TD3's deterministic
    rejax = pytest.importorskip("rejax")
    import dataclasses

    for name, a in ALGORITHMS.items():
        fields = {f.name for f in dataclasses.fields(getattr(rejax, a.rejax))}
        assert "num_envs" in fields and (a.rejax_iteration_knob is None or a.rejax_iteration_knob in fields), name
