"""The project's applications: training, the CLI, evaluation, identification and the device commands.

Three rooms: :mod:`agents.commands` (one module per ``halfquad`` subcommand),
:mod:`agents.training` (the training core and its two engines) and
:mod:`agents.policies` (loading policies, and what a trained agent runs with).
The flat modules of 0.4 (``agents.train``, ``agents.config``, ...) still import, for
one release, with a ``DeprecationWarning`` that names the new module.

``agents`` and ``baselines`` are generic import names, and OpenAI Baselines (pip name
``baselines``) installs the same ``baselines``.  Importing ``agents`` checks that the
``baselines`` Python would import is this project's, the one installed beside it, and
fails naming both otherwise, instead of an obscure ImportError deep in a command.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import warnings
from pathlib import Path
from types import ModuleType


def _check_baselines() -> None:
    spec = importlib.util.find_spec("baselines")
    origin = Path(spec.origin).resolve() if spec is not None and spec.origin else None
    ours = Path(__file__).resolve().parent.parent / "baselines" / "__init__.py"
    if origin != ours:
        raise ImportError(
            f"halfquad_gym's agents need the 'baselines' package installed beside them ({ours}), but Python "
            f"finds {'none' if origin is None else origin} first. Another package uses the same import name "
            "(OpenAI Baselines, pip name 'baselines'): uninstall it (pip uninstall baselines) or use a separate "
            "virtual environment for halfquad_gym."
        )


_check_baselines()


#: the modules of 0.4, flat in ``agents/``, and where they live now (kept for one release)
MOVED = {
    "agents.agent": "agents.policies.agent",
    "agents.animate": "agents.commands.animate",
    "agents.bench": "agents.commands.bench",
    "agents.calibrate": "agents.commands.calibrate",
    "agents.callbacks": "agents.training.callbacks",
    "agents.check": "agents.commands.check",
    "agents.checkpoints": "agents.training.saving",
    "agents.config": "agents.training.config",
    "agents.device": "agents.commands.args",
    "agents.evaluate": "agents.commands.compare",
    "agents.history": "agents.policies.action_history",
    "agents.identify": "agents.commands.identify",
    "agents.jax_train": "agents.training.jax_engine",
    "agents.mlp_policy": "agents.policies.mlp",
    "agents.report": "agents.commands.report",
    "agents.run": "agents.commands.run",
    "agents.sweep": "agents.commands.sweep",
    "agents.train": "agents.training.sb3",
    "agents.vec_adapter": "agents.training.vec_adapter",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports a module of :data:`MOVED` by its old name: the new module itself, with a warning."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED else None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        from halfquad_gym.deprecation import deprecation_text

        new = MOVED[spec.name]
        warnings.warn(deprecation_text(f"the module {spec.name}", new), DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module is the new one, already imported."""


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())
