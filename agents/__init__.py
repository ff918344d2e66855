"""The project's applications: training, the CLI, evaluation, identification and the device commands.

``agents`` and ``baselines`` are generic import names, and OpenAI Baselines (pip name
``baselines``) installs the same ``baselines``.  Importing ``agents`` checks that the
``baselines`` Python would import is this project's, the one installed beside it, and
fails naming both otherwise, instead of an obscure ImportError deep in a command.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path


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
