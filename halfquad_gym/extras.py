"""The optional extras (``pip install "halfquad_gym[EXTRA]"``), and the error that names the one to install.

The core install is ``pyproject.toml``'s ``dependencies`` (gymnasium, numpy, scipy,
python-control, matplotlib, PyYAML); the rest is in its extras, and a command that needs
one and finds it missing says which.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import sys
import threading
import types
from collections.abc import Iterator
from typing import Any

__all__ = ["EXTRA_OF_MODULE", "DEFERRED_IMPORTS", "missing_extra", "missing_extra_text", "renderer_imports_deferred"]

#: the extra that brings each optional top-level module
EXTRA_OF_MODULE = {
    "stable_baselines3": "train",
    "torch": "train",
    "tensorboard": "train",
    "tqdm": "train",
    "rich": "train",
    "pygame": "render",
    "ray": "sweep",
    "osqp": "mpc",
    "mkdocs": "docs",
    "jax": "jax",
    "jaxlib": "jax",
    "rejax": "jax-train",
    "gymnax": "jax-train",
    "flax": "jax-train",
    "optax": "jax-train",
    "distrax": "jax-train",
    "rl_zoo3": "dev",
}


def missing_extra(exc: ImportError) -> str | None:
    """The extra whose module ``exc`` failed to import, or None for a module of no extra."""
    name = (exc.name or "").split(".")[0]
    return EXTRA_OF_MODULE.get(name)


def missing_extra_text(exc: ImportError, needed_by: str | None = None) -> str:
    """``exc``'s message with the extra to install, in one line; unchanged where it already says how.

    ``needed_by`` names what needed it (``"--engine jax"``): the JAX engine asks for
    ``jax-train``, not just ``jax``.
    """
    text = str(exc)
    if "pip install" in text:
        return text
    extra = missing_extra(exc)
    if extra is None:
        return text
    if needed_by == "--engine jax" and extra == "jax":
        extra = "jax-train"
    who = f"{needed_by} needs" if needed_by else "this needs"
    clone = f'pip install -e ".[{extra}]"'
    return f'{text}: {who} the {extra} extra: pip install "halfquad_gym[{extra}]" (in a clone: {clone})'


#: libraries that gymnax's environments import for renderers that this project never calls (its Pong imports
#: seaborn, and seaborn scipy.stats and pandas: about 1 s of every JAX run's start)
DEFERRED_IMPORTS = ("seaborn",)

_LOADING = threading.Lock()


class _Deferred(types.ModuleType):
    """A stand-in for a module, which imports the real one at the first use of one of its names and then
    answers with it.  (:class:`importlib.util.LazyLoader` would load at once: the ``import`` statement reads the
    module's ``__spec__``.)"""

    def __getattr__(self, attr: str) -> Any:  # only for names the stand-in does not have yet
        with _LOADING:
            if sys.modules.get(self.__name__) is self:
                del sys.modules[self.__name__]
            real = importlib.import_module(self.__name__)
        return getattr(real, attr)


@contextlib.contextmanager
def renderer_imports_deferred() -> Iterator[None]:
    """Import inside this block without loading :data:`DEFERRED_IMPORTS`: ``import seaborn`` there gives a
    stand-in that imports the real module at its first use.

    The stand-ins leave ``sys.modules`` at the block's end, so every import after it (``import seaborn``,
    ``import seaborn.axisgrid``) is the real module's, as without the block.  A module already imported,
    or not installed, is left as it is.
    """
    added = []
    for name in DEFERRED_IMPORTS:
        spec = None if name in sys.modules else importlib.util.find_spec(name)
        if spec is not None:
            stand_in = _Deferred(name)
            stand_in.__spec__ = spec  # what find_spec and the import statement read, without loading it
            sys.modules[name] = stand_in
            added.append((name, stand_in))
    try:
        yield
    finally:
        for name, stand_in in added:
            if sys.modules.get(name) is stand_in:
                del sys.modules[name]
