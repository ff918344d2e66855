"""Atomic file writes (write a temporary file beside the target, then rename it over), JSON reads, and
the user's folder.

A reader never sees a half-written file, and an interrupted write leaves the old file
(or none) in place.  What a command keeps for its user without being asked (the wiring
check's device config, a safety trip's last samples) goes in :func:`user_dir`, never in
the working directory.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "user_dir",
    "cache_dir",
    "USER_DIR_ENV",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_path",
    "read_json",
    "to_json",
    "json_ready",
]


#: the environment variable that moves :func:`user_dir`
USER_DIR_ENV = "HALFQUAD_HOME"


def user_dir() -> Path:
    """The folder where the project keeps its user's own files (not created here).

    ``$HALFQUAD_HOME`` when set; otherwise the platform's folder for an application's
    settings: ``%APPDATA%\\halfquad`` on Windows, ``~/Library/Application Support/halfquad``
    on macOS, ``$XDG_CONFIG_HOME/halfquad`` (``~/.config/halfquad``) elsewhere.
    """
    if os.environ.get(USER_DIR_ENV):
        return Path(os.environ[USER_DIR_ENV]).expanduser()
    if sys.platform == "win32" and os.environ.get("APPDATA"):
        return Path(os.environ["APPDATA"]) / "halfquad"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Application Support" / "halfquad"
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "halfquad"


def cache_dir() -> Path:
    """The folder where the project keeps what it can make again, to save time (not created here).

    ``$HALFQUAD_HOME/cache`` when ``HALFQUAD_HOME`` is set; otherwise the platform's cache
    folder: ``%LOCALAPPDATA%\\halfquad\\cache`` on Windows, ``~/Library/Caches/halfquad`` on
    macOS, ``$XDG_CACHE_HOME/halfquad`` (``~/.cache/halfquad``) elsewhere.  Deleting it loses
    nothing but time.
    """
    if os.environ.get(USER_DIR_ENV):
        return Path(os.environ[USER_DIR_ENV]).expanduser() / "cache"
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "halfquad" / "cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "halfquad"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "halfquad"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    For libraries that write files themselves (matplotlib, Stable-Baselines3).  The
    temporary name keeps ``path``'s suffix (or ``suffix``) so such libraries do not
    add their own.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=suffix if suffix is not None else path.suffix, dir=path.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp creates 0600; give the usual mode
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (fsynced before the rename)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def read_json(path: str | os.PathLike[str], kind: str) -> object:
    """The JSON document in ``path``; ``kind`` names the file in the errors (e.g. ``"profile file"``).

    A missing file raises ``FileNotFoundError`` ("no such profile file: PATH"), a file
    that is not JSON (or not UTF-8) ``ValueError`` ("PATH: not a JSON profile file (...)").
    """
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"no such {kind}: {p}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not a JSON {kind} ({exc})") from None


def json_ready(obj: Any) -> Any:
    """``obj`` with every inf and NaN as ``None`` and numpy scalars and arrays as Python values
    (JSON has no inf or NaN; Python's ``json`` would write ``Infinity``, which no other reader takes)."""
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # numpy scalars and arrays
        return json_ready(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (see :func:`json_ready`)."""
    return json.dumps(json_ready(obj), indent=indent, allow_nan=False)
