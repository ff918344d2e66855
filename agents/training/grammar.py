"""The grammar of ``--set KEY=VALUE`` and ``--seeds``, one reading for ``train`` (both engines) and ``sweep``."""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["parse_value", "apply_overrides", "parse_seeds", "SEEDS_HELP"]

#: what ``--seeds`` takes, as the flags' help says it
SEEDS_HELP = "A-B (inclusive), a comma-separated list or a mix, e.g. 0-4, 0,3,7 or 0-1,3"


def parse_value(text: str) -> Any:
    """A ``--set`` value: its YAML value, and a number wherever the text is one.

    YAML 1.1 reads ``3e-4`` as a string (its floats need a dot), so ``learning_rate=3e-4``
    would reach the learner as text; here it is the float 0.0003, as ``0.0003`` is.
    """
    value = yaml.safe_load(text)
    if isinstance(value, str):
        for cast in (int, float):
            try:
                return cast(value)
            except ValueError:
                pass
    return value


def apply_overrides(hp: dict[str, Any], items: list[str] | None) -> dict[str, Any]:
    """``hp`` with each ``KEY=VALUE`` of ``items`` set (values read by :func:`parse_value`).

    Hyperparameter files hold plain values only: a value that looks like code is refused.
    """
    out = dict(hp)
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set takes KEY=VALUE, e.g. learning_rate=3e-4; got {item!r}")
        out[key.strip()] = parse_value(text)
    for k, v in out.items():
        if isinstance(v, str) and ("(" in v or "lambda" in v):
            raise ValueError(f"hyperparameter {k}={v!r} looks like code; only plain values are allowed")
    return out


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: ``A-B`` (inclusive), a comma-separated list, or a mix (``0-1,3``), in the order given.

    Each seed is an integer in [0, 2**32), named once.
    """
    seeds: list[int] = []
    for part in str(text).split(","):
        a, dash, b = part.strip().partition("-")
        try:
            seeds.extend(range(int(a), int(b) + 1) if dash else [int(a)])
        except ValueError:
            raise ValueError(f"--seeds takes {SEEDS_HELP}; got {text!r}") from None
        if dash and int(b) < int(a):
            raise ValueError(f"--seeds: the range {part.strip()!r} runs backwards; give A-B with A <= B")
    if any(not 0 <= s < 2**32 for s in seeds):
        raise ValueError(f"--seeds must be integers in [0, 2**32); got {text!r}")
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"--seeds names {repeated} more than once; name each seed once (got {text!r})")
    return seeds
