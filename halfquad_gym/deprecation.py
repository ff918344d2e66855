"""Renamed names that still work for one release, warning that they go and naming what replaces them."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = ["deprecation_text", "renamed", "renamed_attributes"]

T = TypeVar("T")


def deprecation_text(old: str, new: str) -> str:
    """What a renamed keyword, property or command-line flag says when it is used."""
    return f"{old} is deprecated and goes in the next release; use {new}"


def renamed(old: str, new: str, value: T, stacklevel: int = 3) -> T:
    """``value``, given under the old name ``old``: warn (``DeprecationWarning``, at the caller's caller) and
    return it.

    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     renamed("f(realtime=)", "virtual_clock=", 1, stacklevel=2)
    1
    >>> str(caught[0].message)
    'f(realtime=) is deprecated and goes in the next release; use virtual_clock='
    """
    warnings.warn(deprecation_text(old, new), DeprecationWarning, stacklevel=stacklevel)
    return value


def renamed_attributes(module: str, names: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that serves each old name of ``names`` as its new one, for one release.

    A new name is a name in ``module`` itself or, dotted, a name elsewhere (``"halfquad_gym.suites.X"``).

    >>> import warnings
    >>> get = renamed_attributes("halfquad_gym.suites", {"old_suites": "SUITES"})
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     get("old_suites")[0]
    'protocol'
    >>> str(caught[0].message)
    'halfquad_gym.suites.old_suites is deprecated and goes in the next release; use SUITES'
    """

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new = names[name]
        home, _, attr = new.rpartition(".")
        value = getattr(importlib.import_module(home or module), attr)
        return renamed(f"{module}.{name}", new, value)

    return __getattr__
