"""The installed wheel works outside the checkout: the CLI, the shipped agent and the environment.

The wheel is built with pip (``pip wheel --no-deps``), installed without its dependencies into a
fresh venv that borrows this environment's installed packages through a plain path (no editable
hooks), and run from a directory outside the repository, so nothing can come from the checkout.
"""

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, **kw):
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600, **kw)
    assert res.returncode == 0, f"{cmd}: {res.stdout}\n{res.stderr}"
    return res.stdout


def test_the_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)], cwd=tmp_path)
    (wheel,) = dist.glob("halfquad_gym-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = ("agents/pretrained/best_model.zip", "agents/pretrained_aero2/best_model.zip")
    for needed in (*shipped, "agents/hyperparams/sac.yml", "halfquad_gym/hardware/plant.py"):
        assert needed in names, needed
    assert not any(n.startswith("tests/") for n in names)
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    site = Path(
        _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path).strip()
    )
    # the dependencies, from this environment, as a plain path: its .pth files (an editable install) stay unread
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)], cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run(
        [
            str(py),
            "-c",
            "import halfquad_gym, agents, baselines; print(halfquad_gym.__file__, agents.__file__, baselines.__file__)",
        ],
        cwd=elsewhere,
    )
    assert all(str(site) in f for f in where.split()), where
    assert "usage: halfquad" in _run([str(venv / "bin" / "halfquad"), "--help"], cwd=elsewhere)
    out = _run([str(venv / "bin" / "halfquad"), "eval", "--policy", "pretrained", "--profile", "lab"], cwd=elsewhere)
    assert "7/7 tests pass every spec" in out
    code = "import gymnasium as gym, halfquad_gym; print(gym.make('HalfQuadYaw-v1').reset(seed=0)[0].shape)"
    assert _run([str(py), "-c", code], cwd=elsewhere).strip() == "(5,)"
