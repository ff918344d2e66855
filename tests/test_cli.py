import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import main
from baselines import make_baseline
from halfquad_gym.benchmark import run_protocol

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run([sys.executable, "-m", "agents.cli", *args], cwd=ROOT, capture_output=True, text=True)


def test_version():
    """One version: pyproject.toml reads it from ``halfquad_gym.__version__``, the installed metadata and
    ``halfquad --version`` report it, and the changelog's newest entry is its release."""
    import importlib.metadata
    import tomllib

    import halfquad_gym

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" in project["project"]["dynamic"] and "version" not in project["project"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "halfquad_gym.__version__"}
    assert importlib.metadata.version("halfquad_gym") == halfquad_gym.__version__
    out = run("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"halfquad_gym {halfquad_gym.__version__}"
    top = next(line for line in (ROOT / "docs" / "changelog.md").read_text().split("\n") if line.startswith("## "))
    assert top.startswith(f"## {halfquad_gym.__version__.split('.dev')[0]}"), top


def test_design_pd_prints_the_guide_gains(capsys):
    assert main(["design", "pd", "--po", "7.5", "--tp", "1.25"]) == 0
    out = capsys.readouterr().out
    assert "43.2128" in out and "12.8045" in out and "zeta" in out and "wn" in out


@pytest.mark.parametrize("which", ["lqr", "lqi"])
def test_design_lq_prints_gains_and_poles(capsys, which):
    assert main(["design", which]) == 0
    out = capsys.readouterr().out
    assert "K = [" in out and "closed-loop poles" in out


def test_eval_writes_json_csv_and_plot(tmp_path, capsys):
    j, c, p = tmp_path / "s.json", tmp_path / "s.csv", tmp_path / "s.png"
    assert (
        main(["eval", "--policy", "pd", "--profile", "ideal", "--json", str(j), "--csv", str(c), "--plot", str(p)]) == 0
    )
    out = capsys.readouterr().out
    assert "| lab_square |" in out and "pass" in out
    data = json.loads(j.read_text())
    assert data["records"][0]["test"] == "lab_square" and data["profile"] == "ideal"
    for key in (
        "peak_time_s",
        "overshoot_pct",
        "steady_state_error_deg",
        "rise_time_s",
        "settling_time_s",
        "saturated_time_s",
        "iae",
        "max_abs_voltage",
        "passed",
        "test",
        "profile",
    ):
        assert key in data["records"][0]
    header = c.read_text().splitlines()[0]
    assert header == "test,draw,t,reference,yaw,gyro,voltage"
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.csv", "s.json", "s.png"]  # nothing half-written


@pytest.mark.parametrize(
    "args,needle",
    [
        (
            ["eval", "--policy", "hinf"],
            "unknown policy 'hinf'; valid names: ['kalman-lqi', 'lqi', 'lqr', 'mpc', 'pd', 'pretrained', "
            "'pretrained-aero2']",
        ),
        (
            ["eval", "--policy", "pd", "--profile", "real"],
            "unknown profile 'real'; allowed: ['aero2', 'aero2-randomized', 'ideal', 'lab', 'randomized'] or a *.json",
        ),
        (["design", "pd", "--po", "120"], "po must be"),
        (["identify", "--experiment", "step", "--traces", "missing.csv"], "no such CSV file"),
    ],
)
def test_bad_input_exits_nonzero_naming_what_is_allowed(args, needle):
    out = run(*args)
    assert out.returncode != 0
    assert needle in out.stderr


def test_compare_writes_table_and_overlay(tmp_path):
    assert main(["compare", "--policies", "pd", "lqi", "--profile", "lab", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "scorecard.md").read_text()
    n_pd = run_protocol(make_baseline("pd"), "lab", record=False).n_passed
    assert f"| pd | {n_pd}/7 |" in md and "| lqi | 7/7 |" in md
    data = json.loads((tmp_path / "compare.json").read_text())
    assert (tmp_path / "compare.png").exists() and data["extended"] is False and len(data["scorecards"]) == 2


def test_compare_extended_table_is_the_scorecards_summarised(tmp_path):
    import numpy as np

    from halfquad_gym.benchmark import run_protocol, run_suite

    assert main(["compare", "--policies", "lqi", "mpc", "--suite", "extended", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "compare.json").read_text())
    assert [r["policy"] for r in data["rows"]] == ["lqi", "mpc"] and len(data["scorecards"]) == 6
    for name in ("limit_ratio.png", "disturbance.png", "tracking.png", "compare.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    lqi = data["rows"][0]
    from baselines import make_baseline

    lab = run_protocol(make_baseline("lqi"), "lab")
    assert lqi["protocol"] == f"{lab.n_passed}/7"
    assert lqi["peak_time_ratio"] == pytest.approx(np.median([r["peak_time_ratio"] for r in lab.records]))
    dist = run_suite(make_baseline("lqi"), "disturbance", "lab")
    assert lqi["disturbance"] == f"{dist.n_passed}/6"
    assert lqi["max_deviation_deg"] == pytest.approx(max(r["max_deviation_deg"] for r in dist.records))
    track = run_suite(make_baseline("lqi"), "tracking", "lab")
    assert lqi["tracking_rms_deg"] == pytest.approx(np.median([r["rms_error_deg"] for r in track.records]))
    assert 0 < lqi["compute_median_ms"] <= lqi["compute_max_ms"]
    assert data["rows"][1]["solver"]["fallbacks"] == 0
    md = (tmp_path / "scorecard.md").read_text()
    assert "| lqi | 7/7 |" in md and "max dev. (deg)" in md and "QP solves" in md
    # tables narrow enough for a page's column: the comparison is two tables, none over 9 columns
    assert max(line.count("|") - 1 for line in md.splitlines() if line.startswith("|")) <= 9
    assert md.startswith("| controller | lab specs |") and "\n\n| controller | disturbance |" in md
    # one heading per scorecard, naming its suite, so the page's sections (and their links) differ
    headings = [line for line in md.split("\n") if line.startswith("### ")]
    assert headings == [
        f"### {p} on `lab`: {s}"
        for p in ("lqi", "mpc")
        for s in ("the protocol", "the disturbance suite", "the tracking suite")
    ]


def test_compare_refuses_an_unknown_suite(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["compare", "--policies", "lqi", "--suite", "wide", "--out", str(tmp_path)])
    assert "invalid choice: 'wide'" in capsys.readouterr().err


def test_identify_json(tmp_path):
    j = tmp_path / "id.json"
    assert main(["identify", "--experiment", "free-decay", "--profile", "ideal", "--json", str(j)]) == 0
    data = json.loads(j.read_text())
    assert data["free-decay"]["Dy"] == pytest.approx(0.022, rel=0.02)
    assert "Dy_residual" in data["free-decay"]


@pytest.mark.parametrize("command", ["design", "eval", "compare", "train", "identify", "run", "report", "bench"])
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0 and "usage: halfquad" in capsys.readouterr().out


def test_animate_writes_a_gif_of_the_policies_side_by_side(tmp_path):
    """``halfquad animate``: one frame per 1/fps s of the window, each policy's top view side by side."""
    from PIL import Image

    out = tmp_path / "a.gif"
    assert (
        main(["animate", "--policies", "pd", "lqi", "--start", "9", "--end", "10", "--fps", "5", "--out", str(out)])
        == 0
    )
    im = Image.open(out)
    assert im.n_frames == 6 and im.size == (800, 400)  # 9.0, 9.2, ..., 10.0 s; two 400 px views
    assert main(["animate", "--start", "5", "--end", "2", "--gif", str(tmp_path / "b.gif")]) == 2


def test_eval_of_mpc_reports_its_solves_and_fallbacks(capsys):
    pytest.importorskip("osqp")
    assert main(["eval", "--policy", "mpc", "--profile", "lab"]) == 0
    out = capsys.readouterr().out
    assert "7/7 tests pass" in out and "QP solves over 7000 planned steps, 0 fallbacks" in out


def test_identify_prints_each_residual_ratio_and_writes_strict_json(tmp_path, capsys):
    """The bootstrap prints ``residual_ratio`` per experiment (as docs/identification.md says), and
    ``--json`` is JSON any reader takes: no ``Infinity`` or ``NaN`` (an unbounded interval is null)."""
    path = tmp_path / "r.json"
    assert main(["identify", "--experiment", "free-decay", "--bootstrap", "10", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "residual_ratio" in out and "free-decay " in out.split("residual_ratio")[1]
    text = path.read_text()
    assert "Infinity" not in text and "NaN" not in text
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))


@pytest.mark.parametrize(
    "old, new, dest, value, warning",
    [
        (
            ["train", "--validation", "protocol"],
            ["train", "--select-on", "protocol"],
            "select_on",
            "protocol",
            "--validation is deprecated and goes in the next release; use --select-on",
        ),
        (
            ["train", "--select-on", "lab"],
            ["train", "--select-on", "protocol"],
            "select_on",
            "protocol",
            "--select-on lab is deprecated and goes in the next release; use --select-on protocol",
        ),
        (
            ["train", "--validation", "suite"],
            ["train", "--select-on", "validation"],
            "select_on",
            "validation",
            "--validation is deprecated and goes in the next release; use --select-on",
        ),
        (
            ["compare", "--policies", "pd", "--out", "d", "--suite", "extended"],
            ["compare", "--policies", "pd", "--out", "d", "--extended"],
            "extended",
            True,
            "--suite is deprecated and goes in the next release; use --extended",
        ),
        (
            ["compare", "--policies", "pd", "--out", "d", "--suite", "lab"],
            ["compare", "--policies", "pd", "--out", "d"],
            "extended",
            False,
            "--suite is deprecated and goes in the next release; use --extended",
        ),
        (
            ["identify", "--experiment", "step", "--csv", "a.csv", "b.csv"],
            ["identify", "--experiment", "step", "--traces", "a.csv", "b.csv"],
            "traces",
            ["a.csv", "b.csv"],
            "--csv is deprecated and goes in the next release; use --traces",
        ),
        (
            ["identify", "--experiment", "step", "--csv-out", "d"],
            ["identify", "--experiment", "step", "--traces-out", "d"],
            "traces_out",
            "d",
            "--csv-out is deprecated and goes in the next release; use --traces-out",
        ),
        (
            ["animate", "--out", "a.gif"],
            ["animate", "--gif", "a.gif"],
            "gif",
            "a.gif",
            "--out is deprecated and goes in the next release; use --gif",
        ),
        (
            ["check", "--out", "x.json"],
            ["check", "--write-config", "x.json"],
            "write_config",
            "x.json",
            "--out is deprecated and goes in the next release; use --write-config",
        ),
    ],
)
def test_renamed_flags_keep_their_old_names_for_one_release(old, new, dest, value, warning, capsys):
    """One word per idea: --out is a directory, --csv an output file, a suite a set of tests.  The old
    spellings still parse to the same value, with a warning that names the new flag."""
    from agents.cli import build_parser

    parser = build_parser()
    assert getattr(parser.parse_args(new), dest) == value
    assert capsys.readouterr().err == ""
    assert getattr(parser.parse_args(old), dest) == value
    assert capsys.readouterr().err == f"warning: {warning}\n"


def test_the_old_and_the_new_flag_together_are_refused(capsys):
    from agents.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["animate", "--out", "a.gif", "--gif", "b.gif"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_every_option_of_every_command_says_what_it_does():
    """``halfquad CMD --help`` explains each flag and argument (compare's --policies and --seed had none)."""
    import argparse

    from agents.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    silent = [
        f"{name} {a.option_strings or a.dest}"
        for name, p in sub.choices.items()
        for a in p._actions
        if a.help is None and "-h" not in a.option_strings
    ]
    assert silent == [], silent


#: run ``halfquad ARGS`` in a process that cannot import the modules named in REFUSE (an install without an extra)
WITHOUT = """
import sys
refused = set(sys.argv[1].split(","))
class Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in refused:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Refuse())
from agents.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _without(modules: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-c", WITHOUT, modules, *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=300
    )


def test_the_jax_engine_without_jax_names_the_extra_to_install(tmp_path):
    r = _without("jax,jaxlib,rejax,gymnax", "train", "--engine", "jax", "--out", str(tmp_path / "runs"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr[-2000:]
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("halfquad train: error: No module named") and (
        'the jax-train extra: pip install "halfquad_gym[jax-train]"' in line
    ), line
    assert not (tmp_path / "runs").exists()


def test_compare_checks_every_policy_before_scoring_any(tmp_path):
    """Without OSQP, ``compare --policies pd lqi mpc`` fails at once, naming the mpc extra, and scores nothing."""
    r = _without("osqp", "compare", "--policies", "pd", "lqi", "mpc", "--out", str(tmp_path / "cmp"), cwd=tmp_path)
    assert r.returncode == 2 and "scored" not in r.stdout, (r.stdout, r.stderr)
    assert r.stderr.strip() == 'halfquad compare: error: the MPC baseline needs OSQP: pip install "halfquad_gym[mpc]"'
    assert not (tmp_path / "cmp").exists()


def test_the_console_entry_runs_main_and_freezes_the_objects_for_the_exit(capsys):
    """``halfquad`` (and ``python train.py``) return :func:`main`'s status, with every object alive moved out
    of the collector's sight for the exit (``gc.freeze``); ``main`` itself, as tests call it, freezes nothing."""
    import gc
    import tomllib

    from agents.cli import console_main

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["halfquad"] == "agents.cli:console_main"
    assert "console_main" in (ROOT / "train.py").read_text()
    gc.unfreeze()
    try:
        assert main([]) == 2 and gc.get_freeze_count() == 0  # no command: the help, status 2
        assert console_main([]) == 2 and gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    assert "COMMAND" in capsys.readouterr().out


def test_the_api_only_env_keeps_the_task_s_contract():
    """``halfquad bench single``'s ceiling, ``ApiOnly``, hands back what ``HalfQuadYaw-v1`` does (the
    observation's shape and dtype, the info's keys, the truncation after 20 s at 50 Hz), and refuses a bad
    action in one line as the task does: so its speed bounds that of any environment with the task's API."""
    import gymnasium as gym
    import numpy as np

    from agents.commands.bench import ApiOnly

    api = gym.make(gym.envs.registration.EnvSpec("ApiOnly-v0", entry_point=ApiOnly))
    ours = gym.make("HalfQuadYaw-v1")
    (o1, i1), (o2, i2) = api.reset(seed=0), ours.reset(seed=0)
    assert o1.shape == o2.shape and o1.dtype == o2.dtype and set(i1) == set(i2)
    a = np.array([0.5], dtype=np.float32)
    steps = [api.step(a) for _ in range(ours.unwrapped.n_steps)]
    s1, s2 = steps[0], ours.step(a)
    assert s1[0].shape == s2[0].shape and s1[0].dtype == s2[0].dtype and set(s1[4]) == set(s2[4])
    assert isinstance(s1[1], float) and not any(s[3] for s in steps[:-1]) and steps[-1][3]
    with pytest.raises(ValueError, match="finite"):
        api.unwrapped.step(np.array([np.nan]))
