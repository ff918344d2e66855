"""Renamed names that still work for one release, warning that they go and naming what replaces them."""

from __future__ import annotations

import warnings
from typing import TypeVar

__all__ = ["deprecation_text", "renamed"]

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
