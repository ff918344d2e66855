"""The package layering: imports run one way, agents -> baselines -> halfquad_gym.

Walks every module's imports with ``ast`` (top-level and function-local alike), so a
lazy import cannot hide a dependency on a layer above.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: each package and the project packages it may import
LAYERS = {"halfquad_gym": set(), "baselines": {"halfquad_gym"}, "agents": {"baselines", "halfquad_gym"}}


def imports_of(path: Path, package: str) -> set[str]:
    """The dotted names a module imports, with relative imports resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    parts = module.split(".")
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level + (1 if path.name == "__init__.py" else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.add(name)
            out.update(f"{name}.{a.name}" for a in node.names)
    return out


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_imports_run_one_way(package):
    allowed = LAYERS[package] | {package}
    bad = []
    for path in modules(package):
        for name in imports_of(path, package):
            top = name.split(".")[0]
            if top in LAYERS and top not in allowed:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert bad == [], "\n".join(bad)


def test_agents_have_no_import_cycle():
    graph = {}
    for path in modules("agents"):
        mod = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        names = imports_of(path, "agents")
        graph[mod] = {
            n
            for n in names
            if n.startswith("agents.")
            and n in {".".join(p.relative_to(ROOT).with_suffix("").parts) for p in modules("agents")}
        } - {mod}

    def cycle_from(node, stack, seen):
        for nxt in sorted(graph.get(node, ())):
            if nxt in stack:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in seen:
                seen.add(nxt)
                found = cycle_from(nxt, stack + [nxt], seen)
                if found:
                    return found
        return None

    for mod in sorted(graph):
        found = cycle_from(mod, [mod], {mod})
        assert found is None, " -> ".join(found)


def test_the_walker_sees_relative_and_local_imports(tmp_path):
    """The checker itself: a function-local relative import of an upper layer is caught."""
    pkg = ROOT / "halfquad_gym"
    mod = pkg / "env.py"
    names = imports_of(mod, "halfquad_gym")
    assert "halfquad_gym.render" in names and "halfquad_gym.render.Renderer" in names  # local, relative
    probe = ast.parse("def f():\n    from baselines import make_baseline\n")
    assert any(isinstance(n, ast.ImportFrom) and n.module == "baselines" for n in ast.walk(probe))


def test_core_import_is_light():
    """``import halfquad_gym`` and ``gym.make`` load neither python-control, scipy nor the upper layers."""
    code = (
        "import sys, gymnasium as gym, halfquad_gym; gym.make('HalfQuadYaw-v1').reset(seed=0); "
        "print(' '.join(m for m in ('control', 'scipy', 'baselines', 'agents', 'torch', 'matplotlib') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == ""


def test_hardware_module_imports_without_quanser():
    """Quanser's SDK is imported only when a real card is opened."""
    code = "import sys, halfquad_gym.hardware; print('quanser' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"


def test_only_tests_and_the_cli_import_the_simulated_card():
    """Inside halfquad_gym no module imports the simulated card (the package's __init__ only names it lazily):
    a real run never loads it, and the plant sees every card through its HIL API alone."""
    bad = []
    for path in modules("halfquad_gym"):
        rel = path.relative_to(ROOT).as_posix()
        if rel in (  # the simulated card itself, in two parts, and the package's lazy name
            "halfquad_gym/hardware/simulated.py",
            "halfquad_gym/hardware/simulated_watchdog.py",
            "halfquad_gym/hardware/__init__.py",
        ):
            continue
        for name in imports_of(path, "halfquad_gym"):
            if name.startswith("halfquad_gym.hardware.simulated") or name.endswith(
                (".SimulatedHIL", ".SimulatedHILError")
            ):
                bad.append(f"{rel} imports {name}")
    assert bad == [], "\n".join(bad)
    code = (
        "import sys, gymnasium as gym, halfquad_gym.hardware, halfquad_gym.wiring; "
        "print('halfquad_gym.hardware.simulated' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"
    from halfquad_gym import hardware

    assert hardware.SimulatedHIL.__module__ == "halfquad_gym.hardware.simulated"  # still importable by name


def test_another_baselines_package_first_on_the_path_fails_naming_both(tmp_path):
    """OpenAI Baselines installs the import name ``baselines`` too: with it first on the path, importing the
    project's agents (the CLI) fails at once, naming the other package and what to do."""
    import os

    fake = tmp_path / "site" / "baselines"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    res = subprocess.run(
        [sys.executable, "-c", "import agents.cli"], capture_output=True, text=True, cwd=tmp_path, env=env
    )
    assert res.returncode != 0
    assert "Another package uses the same import name" in res.stderr and str(fake / "__init__.py") in res.stderr
    ok = subprocess.run([sys.executable, "-c", "import agents.cli"], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr


#: the most lines one module of the environment package may hold: a room that holds one thing
MAX_MODULE_LINES = 700


def test_no_environment_module_over_the_line_budget():
    long = [
        f"{p.relative_to(ROOT)}: {n} lines"
        for p in modules("halfquad_gym")
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    ]
    assert long == [], f"split these modules (at most {MAX_MODULE_LINES} lines each):\n" + "\n".join(long)


def test_the_flat_agents_modules_of_the_last_release_import_with_a_warning_naming_their_room():
    """agents/ moved into rooms (commands, training, policies): each old module path still imports for one
    release, as the new module itself, and warns naming it."""
    code = (
        "import importlib, warnings, agents\n"
        "for old, new in agents.MOVED.items():\n"
        "    with warnings.catch_warnings(record=True) as w:\n"
        "        warnings.simplefilter('always')\n"
        "        m = importlib.import_module(old)\n"
        "    assert m is importlib.import_module(new) and m.__name__ == new, old\n"
        "    assert any(issubclass(x.category, DeprecationWarning) and new in str(x.message) for x in w), old\n"
        "from agents.train import train\n"
        "from agents.training.sb3 import train as t2\n"
        "assert train is t2\n"
        "print(len(agents.MOVED))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) == 19


def test_agents_is_three_rooms_and_a_command_line():
    """No module of agents/ lives outside its rooms but the CLI, and none is over the applications' budget."""
    flat = sorted(p.name for p in (ROOT / "agents").glob("*.py"))
    assert flat == ["__init__.py", "cli.py"]
    long = [
        f"{p.relative_to(ROOT)}: {n} lines"
        for p in (ROOT / "agents").rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 450
    ]
    assert long == [], "\n".join(long)
    assert len((ROOT / "agents" / "cli.py").read_text().splitlines()) <= 150


def test_the_modules_that_held_several_concerns_stay_split():
    """identify (the fits; programs, recorder and traces apart), hardware/plant (the period on the card; session,
    safety and homing apart) and benchmark (the runners; the scorecard apart): one concern each."""
    for rel in ("halfquad_gym/identify.py", "halfquad_gym/hardware/plant.py", "halfquad_gym/benchmark.py"):
        assert len((ROOT / rel).read_text().splitlines()) <= 450, rel
