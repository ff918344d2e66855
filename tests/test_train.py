import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main as cli
from agents.training.sb3 import TrainConfig, load_hyperparams
from tests.close import assert_records_agree

ROOT = Path(__file__).resolve().parents[1]
RUN_FILES = ("model.zip", "best_model.zip", "config.yaml", "scorecard.json", "scorecard.md", "step_response.png")


def only_run(out: Path) -> Path:
    runs = list(out.iterdir())
    assert len(runs) == 1
    return runs[0]


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_training_smoke_through_the_cli(tmp_path, algo):
    args = [
        "train",
        "--learners",
        "1",
        "--algo",
        algo,
        "--timesteps",
        "512",
        "--n-envs",
        "2",
        "--eval-freq",
        "256",
        "--checkpoint-freq",
        "256",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    if algo == "ppo":
        args += ["--set", "n_steps=64", "--set", "batch_size=64"]
    assert cli(args) == 0
    run = only_run(tmp_path)
    assert run.name.startswith(f"HalfQuadYaw-v1__{algo}__0__")
    for f in RUN_FILES:
        assert (run / f).exists(), f
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    card = json.loads((run / "scorecard.json").read_text())
    assert card["summary"]["tests"] == 7 and card["records"][0]["test"] == "lab_square"
    evals = json.loads((run / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals] == [256 * (i + 1) for i in range(len(evals))]
    cfg = TrainConfig.load(run / "config.yaml")
    assert cfg.algo == algo and cfg.timesteps == 512 and cfg.n_envs == 2
    # the saved config rebuilds the agent for evaluation
    assert cli(["eval", "--policy", str(run / "best_model.zip"), "--profile", "ideal"]) == 0


def test_config_round_trip(tmp_path):
    cfg = TrainConfig(algo="td3", timesteps=1234, seed=7, hyperparams=load_hyperparams("td3"))
    cfg.save(tmp_path / "c.yaml")
    assert TrainConfig.load(tmp_path / "c.yaml") == cfg


@pytest.mark.parametrize("version", [1, 2])
def test_runs_trained_on_v0_are_refused_with_the_reason(tmp_path, version):
    """Configs before version 3 trained on HalfQuadYaw-v0, whose observation held the absolute reference."""
    import yaml

    data = {"algo": "sac", "timesteps": 1000, "version": version}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=r"trained on HalfQuadYaw-v0.*HalfQuadYaw-v1.*retrain"):
        TrainConfig.load(tmp_path / "config.yaml")


def test_hyperparams_overrides_and_plain_values(tmp_path):
    hp = load_hyperparams("sac", overrides=["learning_rate=3e-4", "policy_kwargs={net_arch: [32, 32]}"])
    assert hp["learning_rate"] == 3e-4 and hp["policy_kwargs"] == {"net_arch": [32, 32]}
    bad = tmp_path / "bad.yml"
    bad.write_text("HalfQuadYaw-v1:\n  policy_kwargs: 'dict(net_arch=[8])'\n")
    with pytest.raises(ValueError, match="looks like code"):
        load_hyperparams("sac", bad)
    with pytest.raises(ValueError, match="--set takes KEY=VALUE"):
        load_hyperparams("sac", overrides=["learning_rate"])


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--algo", "dqn"], "invalid choice: 'dqn'"),
        (["--timesteps", "-5"], "argument --timesteps: must be a positive integer, got -5"),
        (["--n-envs", "0"], "argument --n-envs: must be a positive integer, got 0"),
        (["--eval-freq", "x"], "argument --eval-freq: must be an integer, got 'x'"),
        (
            ["--profile", "mars"],
            "argument --profile: must be one of ['aero2', 'aero2-randomized', 'ideal', 'lab', "
            "'randomized'] or a *.json profile file, got 'mars'",
        ),
        (["--profile", "nowhere.json"], "argument --profile: must name an existing profile file: no such file"),
        (["--resume", "nowhere"], "no checkpoint"),
    ],
)
def test_bad_arguments_exit_nonzero_with_a_message(args, needle, tmp_path):
    out_flag = [] if "--resume" in args else ["--out", str(tmp_path)]  # --resume takes the saved --out
    out = subprocess.run([sys.executable, "train.py", *out_flag, *args], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode != 0
    assert needle in out.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_saves_everything_and_resume_continues(tmp_path, sig):
    """Ctrl-C and SIGTERM (batch schedulers, docker stop) both save the run, whatever
    signal disposition the process inherited."""
    from stable_baselines3 import SAC

    cmd = [
        sys.executable,
        "train.py",
        "--learners",
        "1",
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
        "--set",
        "learning_starts=100",
    ]
    # started with SIGINT ignored, as a background job is: training must install its own handler
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline:  # wait until it is in the training loop
            runs = list(tmp_path.iterdir())
            if runs and (runs[0] / "tb").exists() and any((runs[0] / "tb").rglob("events.out.tfevents.*")):
                break
            time.sleep(0.2)
        time.sleep(3.0)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    run = only_run(tmp_path)
    for f in ("model.zip", "replay_buffer.pkl", "config.yaml"):
        assert (run / f).exists(), f
    assert "interrupted at" in err
    steps_at_interrupt = SAC.load(run / "model.zip").num_timesteps
    assert 0 < steps_at_interrupt < 200000
    wall = TrainConfig.load(run / "config.yaml").wall_s
    assert wall >= 3.0  # the wall time so far is saved with the run
    total = steps_at_interrupt + 300
    out = subprocess.run(
        [sys.executable, "train.py", "--resume", str(run), "--timesteps", str(total), "--no-progress"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert f"resuming {run} at {steps_at_interrupt}" in out.stderr
    final = SAC.load(run / "model.zip").num_timesteps
    assert total <= final < total + 10  # continues the count (a vector step adds n_envs)
    saved = TrainConfig.load(run / "config.yaml")
    assert saved.timesteps == total and saved.wall_s > wall  # wall_s continues
    assert (run / "scorecard.json").exists()
    assert not [p for p in run.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_train_on_a_profile_file_and_run_the_agent_on_the_card(tmp_path):
    """The documented last step (docs/hardware.md): train on the identified profile, run the agent back on
    the (simulated) device."""
    import dataclasses

    from halfquad_gym.params import get_profile

    prof = tmp_path / "my_aero.json"
    dataclasses.replace(get_profile("lab").nominal, Dy=0.025, thrust_lag=0.02).save(prof)
    out = tmp_path / "runs"
    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "256",
                "--n-envs",
                "2",
                "--eval-freq",
                "0",
                "--checkpoint-freq",
                "0",
                "--profile",
                str(prof),
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    run = only_run(out)
    assert TrainConfig.load(run / "config.yaml").profile == str(prof)
    card = json.loads((run / "scorecard.json").read_text())
    assert card["profile"] == "my_aero.json"
    log = tmp_path / "card.json"
    assert (
        cli(
            [
                "run",
                "--policy",
                str(run / "best_model.zip"),
                "--profile",
                str(prof),
                "--hardware",
                "--simulated-card",
                "--virtual-clock",
                "--card-profile",
                str(prof),
                "--seconds",
                "4",
                "--csv",
                str(tmp_path / "r.csv"),
                "--card-log",
                str(log),
            ]
        )
        == 0
    )
    rec = json.loads(log.read_text())
    assert rec["closed"] and set(rec["analog"].values()) == {0.0} and set(rec["digital"].values()) == {0}


def test_resume_keeps_the_evaluation_schedule_in_environment_steps(tmp_path):
    base = ["train", "--learners", "1", "--n-envs", "2", "--eval-freq", "256", "--checkpoint-freq", "0"]
    base.append("--no-progress")
    assert cli([*base, "--timesteps", "256", "--out", str(tmp_path)]) == 0
    run = only_run(tmp_path)
    first = json.loads((run / "evaluations.json").read_text())
    assert cli(["train", "--resume", str(run), "--timesteps", "768", "--no-progress"]) == 0
    evals = json.loads((run / "evaluations.json").read_text())
    assert [e["timesteps"] for e in evals] == [256, 512, 768]  # every 256 environment steps, across the resume
    assert evals[1]["wall_s"] > first[0]["wall_s"]  # wall time continues


def test_hyperparameter_files_train_through_rl_zoo3_and_eval_scores_the_zoo_agent(tmp_path, capsys):
    """The documented Zoo command (docs/training.md) on our SAC file: 2000 steps through ``python -m rl_zoo3.train``,
    at a control period of 0.04 s given in the Zoo's ``--env-kwargs``.  ``halfquad eval`` then scores the Zoo's
    model at the period its ``args.yml`` records, as the protocol scores the same SB3 model loaded by hand; the
    model copied away from its Zoo folder scores with the task's defaults (0.02 s), or ``--dt``."""
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is in the dev extra")
    from stable_baselines3 import SAC

    from halfquad_gym.benchmark import run_protocol

    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "sac",
        "--env",
        "HalfQuadYaw-v1",
        "--gym-packages",
        "halfquad_gym",
        "--conf-file",
        str(ROOT / "agents" / "hyperparams" / "sac.yml"),
        "-n",
        "2000",
        "--eval-freq",
        "-1",
        "--log-folder",
        str(tmp_path),
        "--seed",
        "0",
        "--env-kwargs",
        "dt:0.04",
    ]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    (model,) = tmp_path.glob("sac/HalfQuadYaw-v1_*/HalfQuadYaw-v1.zip")
    sac = SAC.load(model)
    assert sac.num_timesteps >= 2000 and sac.policy.net_arch == [64, 64]
    assert "Using 4 environments" in out.stdout  # n_envs from our file
    capsys.readouterr()

    def scored(path, *flags):
        assert cli(["eval", "--policy", str(path), "--json", str(tmp_path / "s.json"), *flags]) == 0
        return json.loads((tmp_path / "s.json").read_text())["records"], capsys.readouterr().err

    def by_hand(dt):
        return json.loads(run_protocol(sac, profile="lab", dt=dt, seed=0).to_json())["records"]

    records, said = scored(model)
    assert "a sac agent; its environment from rl-zoo3's args.yml beside it (env_kwargs; dt 0.04 s)" in said, said
    assert_records_agree(records, by_hand(0.04))
    bare = tmp_path / "mine" / "model.zip"
    bare.parent.mkdir()
    bare.write_bytes(model.read_bytes())
    records, said = scored(bare)
    assert "no settings beside it: the task's defaults, dt 0.02 s (--dt to change)" in said, said
    assert_records_agree(records, by_hand(0.02))
    assert_records_agree(scored(bare, "--dt", "0.04")[0], by_hand(0.04))


def test_a_file_that_is_no_model_fails_in_one_line(tmp_path, capsys):
    """A zip without SB3's data (beside a config.yaml, as in a run directory) and random bytes: one line each,
    naming the file and what a model is, no traceback and no doubled prefix."""
    import zipfile

    with zipfile.ZipFile(tmp_path / "notes.zip", "w") as z:
        z.writestr("hello.txt", "hi")
    (tmp_path / "noise.zip").write_bytes(bytes(range(256)) * 3)
    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "256",
                "--n-envs",
                "2",
                "--eval-freq",
                "0",
                "--checkpoint-freq",
                "0",
                "--out",
                str(tmp_path / "runs"),
                "--no-progress",
            ]
        )
        == 0
    )
    (tmp_path / "notes.zip").replace(only_run(tmp_path / "runs") / "notes.zip")
    capsys.readouterr()
    for path in (only_run(tmp_path / "runs") / "notes.zip", tmp_path / "noise.zip"):
        assert cli(["eval", "--policy", str(path)]) == 2
        err = capsys.readouterr().err
        assert err == (
            f"halfquad eval: error: {path}: not a Stable-Baselines3 model (a zip with the 'data' entry "
            "that model.save writes)\n"
        ), err


def test_best_model_is_the_best_on_validation_and_the_final_model_is_scored(tmp_path):
    """Every evaluation records the validation and the protocol; best_model.zip is the evaluation with the best
    validation score (re-scored here: the same summary), and the run also scores its final model."""
    from agents.policies.agent import load_agent
    from agents.training.evaluations import selection_score
    from halfquad_gym.benchmark import run_validation

    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "768",
                "--n-envs",
                "2",
                "--eval-freq",
                "256",
                "--checkpoint-freq",
                "0",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    run = only_run(tmp_path)
    evals = json.loads((run / "evaluations.json").read_text())
    assert len(evals) == 3 and all(
        e["validation"]["suite"] == "validation" and e["validation"]["tests"] == 52 and e["tests"] == 7 for e in evals
    )
    best = max(evals, key=selection_score)
    again = run_validation(load_agent(run / "best_model.zip"), profile="lab").summary()
    want = best["validation"]
    assert again["passed"] == want["passed"] and again["mean_iae"] == pytest.approx(want["mean_iae"], rel=1e-9)
    final = json.loads((run / "scorecard_final.json").read_text())
    assert final["summary"]["tests"] == 7 and "final model" in final["policy"]
    assert TrainConfig.load(run / "config.yaml").select_on == "validation"


def test_validation_plants_widen_the_suite_that_picks_the_best_model(tmp_path):
    """``--validation-plants 1``: every evaluation ranks on the nominal and one drawn plant (26 tests), the
    config keeps it, and the best model re-scored on that suite gives the recorded summary."""
    from agents.policies.agent import load_agent
    from agents.training.evaluations import selection_score
    from halfquad_gym.benchmark import run_validation

    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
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
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    run = only_run(tmp_path)
    evals = json.loads((run / "evaluations.json").read_text())
    assert len(evals) == 2 and all(e["validation"]["tests"] == 26 for e in evals)
    assert TrainConfig.load(run / "config.yaml").validation_plants == 1
    again = run_validation(load_agent(run / "best_model.zip"), profile="lab", n_plants=1).summary()
    want = max(evals, key=selection_score)["validation"]
    assert again["passed"] == want["passed"] and again["mean_iae"] == pytest.approx(want["mean_iae"], rel=1e-9)
    with pytest.raises(SystemExit):
        cli(["train", "--validation-plants", "-1", "--out", str(tmp_path)])


def test_runs_from_before_the_validation_suite_keep_their_rule(tmp_path):
    import yaml

    cfg = TrainConfig(algo="sac", timesteps=1000)
    newer = ("select_on", "reward_weights", "average_steps", "action_history", "engine", "stop_after", "learners")
    data = {k: v for k, v in cfg.__dict__.items() if k not in newer}
    data["version"] = 3
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    old = TrainConfig.load(tmp_path / "config.yaml")
    # and on the task's reward, unaveraged, without a history, by SB3: runs before versions 5, 6 and 8 were neither
    assert old.select_on == "protocol" and old.reward_weights is None and old.average_steps == 0
    assert old.action_history == 0 and old.init is None and old.engine == "sb3" and old.version == 13
    assert old.validation_plants == 3 and old.stop_after == 0 and old.learners == 1  # to their budget, one learner
    with pytest.raises(ValueError, match=r"select_on must be one of \['validation', 'protocol'\], got 'best'"):
        TrainConfig(select_on="best").validate()
    # version 8 named the ranking suite "validation: suite | protocol"
    for before, after in (("suite", "validation"), ("protocol", "protocol")):
        data = {**{k: v for k, v in cfg.__dict__.items() if k != "select_on"}, "version": 8, "validation": before}
        (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
        assert TrainConfig.load(tmp_path / "config.yaml").select_on == after
    data["version"] = 9  # a current config has no such key
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['validation'\]"):
        TrainConfig.load(tmp_path / "config.yaml")
    with pytest.raises(ValueError, match=r"engine must be one of \['sb3', 'jax'\], got 'torch'"):
        TrainConfig(engine="torch").validate()


def test_progress_bar_only_on_a_terminal_and_evaluations_as_plain_lines(tmp_path):
    """Redirected to a file, python train.py writes no progress-bar redraws, one line per evaluation."""
    cmd = [
        sys.executable,
        "train.py",
        "--learners",
        "1",
        "--timesteps",
        "512",
        "--n-envs",
        "2",
        "--eval-freq",
        "256",
        "--checkpoint-freq",
        "0",
        "--out",
        str(tmp_path),
    ]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "\r" not in res.stderr and "steps/s" not in res.stderr and "it/s" not in res.stderr
    evals = [line for line in res.stderr.splitlines() if line.startswith("[eval ")]
    assert len(evals) == 2 and all("validation" in line for line in evals)


def test_rl_zoo_linear_schedules(tmp_path):
    """``learning_rate=lin_0.001`` is rl-zoo3's linear decay: 1e-3 at the start, 0 at the end, and it survives a
    save and a load; anything else that is not a number is refused, naming the key."""
    from stable_baselines3 import SAC

    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "256",
                "--n-envs",
                "2",
                "--eval-freq",
                "0",
                "--checkpoint-freq",
                "0",
                "--set",
                "learning_rate=lin_0.001",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    model = SAC.load(only_run(tmp_path) / "model.zip")
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.lr_schedule(0.0) == 0.0
    assert (
        cli(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "256",
                "--set",
                "learning_rate=exp_0.1",
                "--out",
                str(tmp_path / "b"),
                "--no-progress",
            ]
        )
        == 2
    )
    assert not (tmp_path / "b").exists()


def test_training_with_disturbances_keeps_them_in_its_config_and_its_envs(tmp_path, capsys):
    from agents.training.sb3 import make_env
    from halfquad_gym.disturbances import TorqueStep, make_disturbances

    spec = '[{"kind": "torque_step", "torque": [-0.03, 0.03], "start": [2, 18]}]'
    args = [
        "train",
        "--learners",
        "1",
        "--algo",
        "ppo",
        "--timesteps",
        "256",
        "--n-envs",
        "2",
        "--eval-freq",
        "0",
        "--set",
        "n_steps=128",
        "--set",
        "batch_size=64",
        "--out",
        str(tmp_path),
        "--disturbance",
        spec,
    ]
    assert cli(args) == 0
    assert "every training episode meets" in capsys.readouterr().err
    (run,) = tmp_path.iterdir()
    cfg = TrainConfig.load(run / "config.yaml")
    assert make_disturbances(cfg.disturbance) == (TorqueStep((-0.03, 0.03), start=(2, 18)),)
    env = make_env(cfg)
    env.reset()
    trace = env.venv.plant.trace
    levels = trace.torque.max(axis=1) + trace.torque.min(axis=1)  # one nonzero level per plant
    assert trace is not None and all(0 < abs(x) <= 0.03 for x in levels)
    env.close()


@pytest.mark.parametrize(
    ("spec", "needle"),
    [("{not json", "--disturbance must be JSON"), ('{"kind": "wind"}', "'kind' must be one of")],
)
def test_a_bad_training_disturbance_fails_before_training(spec, needle, tmp_path, capsys):
    assert cli(["train", "--timesteps", "100", "--out", str(tmp_path), "--disturbance", spec]) == 2
    assert needle in capsys.readouterr().err and not any(tmp_path.iterdir())


def test_shaped_training_keeps_its_weights_in_config_and_env_and_resumes_with_them(tmp_path, capsys):
    from agents.training.sb3 import make_env
    from halfquad_gym.task import RewardWeights

    args = [
        "train",
        "--learners",
        "1",
        "--algo",
        "ppo",
        "--timesteps",
        "256",
        "--n-envs",
        "2",
        "--eval-freq",
        "0",
        "--set",
        "n_steps=128",
        "--set",
        "batch_size=64",
        "--out",
        str(tmp_path),
        "--reward-weights",
        '{"hold": 0.25, "effort": 0.05}',
    ]
    assert cli(args) == 0
    assert "reward shaped for training: {'hold': 0.25}" in capsys.readouterr().err
    (run,) = tmp_path.iterdir()
    cfg = TrainConfig.load(run / "config.yaml")
    assert cfg.reward_weights == {"hold": 0.25}  # only what differs from the task is kept
    env = make_env(cfg)
    assert env.venv.config.reward_weights == RewardWeights(hold=0.25)
    env.close()
    # --resume continues with the saved weights and refuses to change them
    assert cli(["train", "--resume", str(run), "--reward-weights", '{"hold": 1}']) == 2
    assert "--reward-weights" in capsys.readouterr().err


def test_training_shapes_by_default_and_empty_weights_train_on_the_task_reward():
    from agents.commands.args import reward_weights_arg
    from agents.training.config import TRAINING_REWARD_WEIGHTS
    from halfquad_gym.task import REWARD_WEIGHTS, RewardWeights

    assert TrainConfig().reward_weights == TRAINING_REWARD_WEIGHTS == reward_weights_arg(None)
    assert reward_weights_arg("{}") is None and reward_weights_arg(json.dumps(REWARD_WEIGHTS)) is None
    assert RewardWeights.make(None) == RewardWeights.make({}) == RewardWeights()
    assert TrainConfig().reward_weights is not TrainConfig().reward_weights  # no shared default


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("{hold: 1}", "--reward-weights must be a JSON object"),
        ('{"hold": -1}', "'hold' must be a finite number >= 0"),
        ('{"speed": 1}', "unknown reward weight(s) ['speed']"),
    ],
)
def test_bad_reward_weights_fail_before_training(spec, needle, tmp_path, capsys):
    assert cli(["train", "--timesteps", "100", "--out", str(tmp_path), "--reward-weights", spec]) == 2
    assert needle in capsys.readouterr().err and not any(tmp_path.iterdir())


def test_policy_average_is_the_exponential_average_and_swaps_back_exactly():
    import torch

    from agents.training.saving import PolicyAverage
    from agents.training.sb3 import make_env, make_model

    cfg = TrainConfig(algo="sac", timesteps=100, n_envs=2, hyperparams={"learning_starts": 10})
    env = make_env(cfg)
    model = make_model(cfg, env, Path("unused"))
    avg = PolicyAverage(model, horizon=40, n_envs=2)
    keep = math.exp(-2 / 40)
    start = [p.detach().clone() for p in model.actor.parameters()]
    with torch.no_grad():
        for p in model.actor.parameters():
            p.mul_(-0.5)
    trained = [p.detach().clone() for p in model.actor.parameters()]
    for _ in range(7):
        avg.update()
    for a, p0, p1 in zip(avg.average, start, trained, strict=True):  # p1 + (p0 - p1) keep^7
        torch.testing.assert_close(a, p1 + (p0 - p1) * keep**7, rtol=1e-6, atol=1e-7)
    obs = np.random.default_rng(0).normal(0, 0.5, (1, 5)).astype(np.float32)
    with avg.swapped():
        inside = model.predict(obs, deterministic=True)[0]
        assert all(torch.equal(p, a) for p, a in zip(model.actor.parameters(), avg.average, strict=True))
    assert all(torch.equal(p, w) for p, w in zip(model.actor.parameters(), trained, strict=True))  # to the bit
    assert not np.array_equal(inside, model.predict(obs, deterministic=True)[0])
    env.close()


def test_averaged_run_hands_back_the_average_and_resumes_from_its_training_weights(tmp_path):
    import torch

    from agents.policies.agent import load_agent
    from halfquad_gym.benchmark import run_protocol

    args = [
        "train",
        "--learners",
        "1",
        "--algo",
        "ppo",
        "--timesteps",
        "512",
        "--n-envs",
        "2",
        "--eval-freq",
        "256",
        "--set",
        "n_steps=128",
        "--set",
        "batch_size=64",
        "--average-steps",
        "300",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert cli(args) == 0
    (run,) = tmp_path.iterdir()
    cfg = TrainConfig.load(run / "config.yaml")
    assert cfg.average_steps == 300
    state = torch.load(run / "average.pt", weights_only=True)
    final = load_agent(run / "model.zip").model.policy
    # model.zip holds the average, not the training weights
    for p, a in zip(final.parameters(), state["average"], strict=True):
        assert torch.equal(p.detach(), a)
    assert any(not torch.equal(a, w) for a, w in zip(state["average"], state["training"], strict=True))
    card = run_protocol(load_agent(run / "model.zip"), profile="lab", record=False)
    saved = json.loads((run / "scorecard_final.json").read_text())
    assert saved["summary"]["mean_iae"] == pytest.approx(card.summary()["mean_iae"], rel=1e-12)
    # --resume goes on from the training weights and the average
    assert cli(["train", "--resume", str(run), "--timesteps", "768", "--no-progress"]) == 0
    (run / "average.pt").unlink()
    assert cli(["train", "--resume", str(run), "--timesteps", "1024", "--no-progress"]) == 2


def test_bad_average_steps_are_refused():
    with pytest.raises(ValueError, match=r"average_steps must be an integer >= 0 \(0: off\), got -5"):
        TrainConfig(average_steps=-5).validate()
    with pytest.raises(ValueError, match="average_steps must be an integer >= 0"):
        TrainConfig(average_steps=True).validate()


def test_train_and_sweep_flags_come_from_the_config_fields(tmp_path):
    """One source for the options: each flagged TrainConfig field gives train (and sweep) its flag, help and
    check; a bad value is refused by the flag and by TrainConfig.validate with the same words."""
    import argparse
    from dataclasses import fields

    from agents.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    train_flags = {o[2:].replace("-", "_"): a for a in sub.choices["train"]._actions for o in a.option_strings}
    sweep_flags = {o[2:].replace("-", "_"): a for a in sub.choices["sweep"]._actions for o in a.option_strings}
    flagged = [f for f in fields(TrainConfig) if f.metadata.get("help")]
    assert {f.name for f in flagged} == {
        "algo",
        "timesteps",
        "seed",
        "profile",
        "n_envs",
        "device",
        "eval_freq",
        "checkpoint_freq",
        "threads",
        "out",
        "select_on",
        "validation_plants",
        "average_steps",
        "action_history",
        "engine",
        "stop_after",
        "stop_share",
        "learners",
    }
    for f in flagged:
        action = train_flags[f.name]
        assert action.option_strings == [f"--{f.name.replace('_', '-')}"] and action.help == f.metadata["help"]
        assert action.default is None  # "not given": the hyperparameter file or the profile decides
    for name in ("profile", "timesteps", "eval_freq", "action_history", "average_steps", "stop_after", "stop_share"):
        assert sweep_flags[name].help == train_flags[name].help
    bad = {
        "timesteps": 0,
        "n_envs": -1,
        "seed": 2**32,
        "threads": 0,
        "eval_freq": -1,
        "average_steps": -2,
        "action_history": 101,
        "device": "tpu",
        "profile": "mars",
        "validation_plants": 101,
        "stop_after": -1,
        "stop_share": 1.5,
        "learners": 0,
    }
    for name, value in bad.items():
        with pytest.raises(ValueError) as from_config:
            TrainConfig(**{name: value}).validate()
        with pytest.raises(argparse.ArgumentTypeError) as from_flag:
            train_flags[name].type(str(value))
        assert str(from_config.value) == f"{name} {from_flag.value}", name
    # the defaults agree: where the hyperparameter file is silent, train falls back to the config's own
    from agents.commands.train import config_from_args

    silent = tmp_path / "silent.yml"
    silent.write_text("HalfQuadYaw-v1:\n  policy: MlpPolicy\n")
    args = build_parser().parse_args(["train", "--algo", "sac", "--hyperparams", str(silent)])
    cfg, default = config_from_args(args), TrainConfig()
    assert (cfg.n_envs, cfg.timesteps, cfg.eval_freq, cfg.select_on) == (
        default.n_envs,
        default.timesteps,
        default.eval_freq,
        default.select_on,
    )


@pytest.mark.parametrize(("shipped", "algo"), [("pretrained", "sac"), ("pretrained_aero2", "ppo")])
def test_a_model_with_no_settings_is_read_as_the_algorithm_it_is(tmp_path, shipped, algo):
    """An SB3 model saved by a user's own script (here a shipped agent's zip, copied alone): its algorithm from
    the file, the task's defaults for the rest."""
    from agents.policies.agent import agent_config

    bare = tmp_path / "model.zip"
    bare.write_bytes((ROOT / "agents" / shipped / "best_model.zip").read_bytes())
    cfg, source = agent_config(bare)
    assert (cfg.algo, cfg.dt, cfg.action_history, source) == (algo, 0.02, 0, "defaults")
