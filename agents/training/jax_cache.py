"""JAX's persistent compilation cache for the JAX engine: every process after the first on a machine loads the
compiled program instead of compiling it again."""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["CACHE_ENV", "compilation_cache", "cache_entries"]


#: the environment variable that turns the persistent compilation cache off (``off``, ``0`` or ``no``)
CACHE_ENV = "HALFQUAD_JAX_CACHE"


def compilation_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in ``cache_dir()/jax``, so that every process after the
    first on a machine loads the compiled program instead of compiling it again; ``None`` where
    ``$HALFQUAD_JAX_CACHE`` turns it off, or where the folder cannot be made (the run says so in one line, and
    compiles as without a cache).  Call before anything compiles."""
    from halfquad_gym.backend_jax import jax
    from halfquad_gym.fileio import cache_dir

    if os.environ.get(CACHE_ENV, "").strip().lower() in ("off", "0", "no", "false"):
        return None
    path = cache_dir() / "jax"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(
            f"note: no persistent compilation cache: cannot make {path} ({exc.strerror}); the run compiles "
            f"without one ({CACHE_ENV}=off says so at once)",
            file=sys.stderr,
        )
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    # every program of a run is worth keeping: the chunk takes seconds, the evaluation's pieces less
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def cache_entries(path: Path | None) -> int:
    """How many programs the cache at ``path`` holds (0 without one)."""
    return 0 if path is None else sum(1 for _ in path.iterdir())
