"""Bad or unusual input: each gives a clear error (or the corrected result) and loses nothing."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from halfquad_gym import AeroParams, excitation, recording
from halfquad_gym import identify as ident
from halfquad_gym.env import HalfQuadYawEnv
from halfquad_gym.references import LabSquare
from halfquad_gym.vector import HalfQuadYawVectorEnv


class ReturnsNone:
    def build(self, rng, duration):
        return None


# -- environments ----------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda r: HalfQuadYawEnv(schedule=r), lambda r: HalfQuadYawVectorEnv(2, schedule=r)])
def test_custom_reference_must_build_a_schedule(make):
    env = make(ReturnsNone())
    with pytest.raises(ValueError, match=r"ReturnsNone.build\(rng, duration\) returned NoneType; it must return"):
        env.reset(seed=0)


def test_vector_initial_yaw_of_the_wrong_length():
    env = HalfQuadYawVectorEnv(3)
    with pytest.raises(ValueError, match=r"must be one angle or 3 \(one per sub-env\), rad; got shape \(2,\)"):
        env.reset(seed=0, options={"initial_yaw": np.zeros(2)})
    obs, info = env.reset(seed=0, options={"initial_yaw": 0.25})  # one angle for all still works
    assert np.array_equal(info["yaw"], np.full(3, 0.25))
    assert np.allclose(obs[:, 0] + 0.25, info["reference"], atol=1e-3)


def test_vector_env_accepts_what_the_single_env_accepts():
    """A square wave of 0.1 s half period has 201 levels in 20 s: both envs follow it, the same."""
    ref = LabSquare(half_period=0.1)
    single = HalfQuadYawEnv(schedule=ref, profile="ideal")
    vec = HalfQuadYawVectorEnv(2, schedule=ref, profile="ideal")
    single.reset(seed=0, options={"initial_yaw": 0.0})
    vec.reset(seed=0, options={"initial_yaw": 0.0})
    for _ in range(1000):
        _, _, _, _, a = single.step(np.array([0.1]))
        _, _, _, _, b = vec.step(np.full((2, 1), 0.1))
        assert b["reference"][0] == a["reference"] == b["reference"][1]


@pytest.mark.parametrize("make", [HalfQuadYawEnv, lambda **kw: HalfQuadYawVectorEnv(2, **kw)])
def test_episode_shorter_than_one_period(make):
    with pytest.raises(ValueError, match=r"episode_seconds=0.01 s is shorter than one control period \(dt=0.02 s\)"):
        make(episode_seconds=0.01)


# -- identify ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def free_decay():
    return recording.simulate(excitation.free_decay_input(0.002), dt=0.002)


def test_a_free_decay_trace_is_not_a_step_nor_a_staircase(free_decay):
    p = AeroParams()
    with pytest.raises(ValueError, match="not a step trace: the voltage must step from 0 to one constant value"):
        ident.identify_step([free_decay], p.Jy, p.Dy)
    with pytest.raises(ValueError, match="not a friction trace: it needs a staircase of at least 5 voltage levels"):
        ident.identify_friction([free_decay], p.Jy, p.Dy, p.Kyp)


def test_a_step_trace_is_not_a_free_decay():
    p = AeroParams()
    step = recording.simulate(excitation.step_input(0.002, 20.0), dt=0.002)
    with pytest.raises(ValueError, match="not a free-decay trace: it needs at least 1 s at 0 V after the pulse"):
        ident.identify_free_decay(step, p.Jy)


def test_no_motion_and_no_voltage(free_decay):
    still = ident.Trace(free_decay.t, free_decay.voltage, np.zeros_like(free_decay.yaw), np.zeros_like(free_decay.yaw))
    with pytest.raises(ValueError, match="the yaw never moves"):
        ident.identify_free_decay(still, 0.02)
    off = ident.Trace(free_decay.t, np.zeros_like(free_decay.voltage), free_decay.yaw, free_decay.gyro)
    with pytest.raises(ValueError, match="the voltage is 0 throughout"):
        ident.identify_free_decay(off, 0.02)


def test_yaw_in_degrees_is_flagged_and_read_with_yaw_unit_deg(tmp_path, free_decay):
    path = tmp_path / "deg.csv"
    ident.save_csv(ident.Trace(free_decay.t, free_decay.voltage, np.degrees(free_decay.yaw), None), path)
    with pytest.raises(ValueError, match=r"looks like degrees: pass --yaw-unit deg"):
        ident.identify_free_decay(ident.load_csv(path), 0.0219921)
    back = ident.load_csv(path, yaw_unit="deg")
    np.testing.assert_allclose(back.yaw, free_decay.yaw, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="yaw_unit must be 'rad' or 'deg'"):
        ident.load_csv(path, yaw_unit="grad")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--experiment", "step"], "not a step trace"),
        (["--experiment", "calibrate"], "--experiment calibrate fits the guide's published run; it takes no --traces"),
    ],
)
def test_identify_cli_refuses_what_it_cannot_fit(tmp_path, capsys, free_decay, args, needle):
    from agents.cli import main

    path = tmp_path / "fd.csv"
    ident.save_csv(free_decay, path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning reaches the user
        assert main(["identify", *args, "--traces", str(path)]) == 2
    err = capsys.readouterr().err
    assert needle in err and "inf" not in err.replace("info", "")


# -- training ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needle",
    [
        (["--set", "bogus_key=3"], "unknown sac hyperparameter(s) ['bogus_key']; allowed: ["),
        (["--set", "learning_rate=-1"], "sac rejects the hyperparameters"),
        (["--device", "cuda"], "no CUDA device is available here; use --device cpu"),
    ],
)
def test_training_fails_before_the_run_directory_exists(tmp_path, capsys, args, needle):
    import torch

    from agents.cli import main

    if "cuda" in args and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert main(["train", "--timesteps", "64", "--out", str(tmp_path), "--no-progress", *args]) == 2
    assert needle in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # no empty run directory left behind


def test_resume_rejects_flags_that_would_change_the_run(tmp_path, capsys):
    from agents.cli import main

    assert main(["train", "--resume", str(tmp_path), "--algo", "td3", "--n-envs", "8"]) == 2
    err = capsys.readouterr().err
    assert (
        "--algo, --n-envs cannot change it (only --timesteps, --no-stop, --stop-after, --stop-share and "
        "--no-progress can be given)"
    ) in err


def test_training_warns_when_no_evaluation_will_run(tmp_path, capsys):
    from agents.cli import main

    assert (
        main(
            [
                "train",
                "--learners",
                "1",
                "--timesteps",
                "64",
                "--n-envs",
                "2",
                "--eval-freq",
                "10000",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "no evaluation runs within 64 steps (--eval-freq 10000); best_model.zip will be the final model" in (
        capsys.readouterr().err
    )


def test_malformed_config_yaml_beside_an_agent(tmp_path, capsys):
    import shutil

    from agents.cli import main

    root = __import__("pathlib").Path(__file__).resolve().parents[1] / "agents" / "pretrained"
    for f in root.iterdir():
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "config.yaml").write_text("algo: sac\n  timesteps: [unclosed\n")
    zip_ = next(p for p in tmp_path.iterdir() if p.suffix == ".zip")
    assert main(["eval", "--policy", str(zip_)]) == 2
    err = capsys.readouterr().err
    assert "config.yaml: not a valid config.yaml" in err and "Traceback" not in err


# -- eval and compare ----------------------------------------------------------------------
PRETRAINED = __import__("pathlib").Path(__file__).resolve().parents[1] / "agents" / "pretrained"


def test_seed_must_be_a_gymnasium_seed(capsys):
    from agents.cli import main

    with pytest.raises(SystemExit):
        main(["eval", "--policy", "pd", "--seed", "-1"])
    assert "--seed: must be an integer in [0, 2**32), got '-1'" in capsys.readouterr().err


def test_compare_out_must_be_a_directory(tmp_path, capsys):
    from agents.cli import main

    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert main(["compare", "--policies", "pd", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err and f.read_text() == "keep me"


def test_unwritable_outputs_fail_before_the_evaluation(tmp_path, capsys):
    import time

    from agents.cli import main

    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    t0 = time.perf_counter()
    assert main(["eval", "--policy", "lqi", "--profile", "randomized", "--plot", str(blocker / "x.png")]) == 2
    assert time.perf_counter() - t0 < 1.0  # no protocol ran (randomized takes longer than that)
    assert "--plot" in capsys.readouterr().err
    assert main(["eval", "--policy", "lqi", "--json", str(tmp_path)]) == 2
    assert "is a directory; give a file name" in capsys.readouterr().err


def test_dt_with_an_agent_is_rejected(capsys):
    from agents.cli import main

    zip_ = next(PRETRAINED.glob("*.zip"))
    assert main(["eval", "--policy", str(zip_), "--dt", "0.01"]) == 2
    assert "runs at the control period it was trained at (0.02 s); --dt 0.01 is for the baselines" in (
        capsys.readouterr().err
    )


def test_a_yaw_against_the_voltage_is_a_sign_error():
    step = recording.simulate(excitation.step_input(0.002, 20.0), dt=0.002)
    flipped = ident.Trace(step.t, step.voltage, -step.yaw, -step.gyro)
    with pytest.raises(ValueError, match=r"the yaw turns against the voltage \(-\d+ deg under \+20 V\); flip the sign"):
        ident.identify_step([flipped], AeroParams().Jy, AeroParams().Dy)


@pytest.mark.parametrize(
    "make", [lambda **kw: gym.make("HalfQuadYaw-v1", **kw), HalfQuadYawEnv, lambda **kw: HalfQuadYawVectorEnv(2, **kw)]
)
@pytest.mark.parametrize(
    "key, bad", [("dt", "0.02"), ("dt", True), ("episode_seconds", "20"), ("episode_seconds", False)]
)
def test_numeric_keywords_refuse_strings_and_bools_naming_the_keyword(make, key, bad):
    """As actions do: a string or a bool is refused, not read as a number, and the error names the keyword."""
    with pytest.raises(ValueError, match=rf"{key} must be a (positive )?number of seconds.*got {bad!r}"):
        make(**{key: bad})
