"""The third backend: ``jax.numpy``, for the formulas under ``jit`` and ``vmap``.

The same operations as :class:`~halfquad_gym.backend.Floats` and
:class:`~halfquad_gym.backend.Arrays`, so every formula of the simulator, the sensors,
the random streams and the task's core runs on it unchanged
(:mod:`halfquad_gym.jax_env` builds the environment on it).  Importing this module
turns on ``jax_enable_x64``: the physics runs in float64, as on numpy, and the
streams' counters in uint64.

On traced data nothing is known in Python, so nothing branches on it:

* :meth:`Jax.any` is always True and :meth:`Jax.all` always False, and
  :meth:`Jax.max_abs` is infinite.  The formulas use them only for shortcuts (skip a
  masked correction where no row needs it, take a cheaper series where every row is
  small), so the general, masked path runs, with the same values.
* :meth:`Jax.on_rows` and :meth:`Jax.patch` compute every row and keep the rows of
  the mask; :meth:`Jax.solve` is a ``lax.while_loop`` over the whole batch, with the
  rows that are done frozen, for at most its bound of passes.

A row that :meth:`Jax.solve` has not finished after its bound gets NaN (under ``jit``
nothing can raise); on numpy the same case raises ``RuntimeError``.

Requires the ``jax`` extra (``pip install "halfquad_gym[jax]"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (after the x64 switch)
from jax import lax  # noqa: E402

from .backend import ArrayBackend  # noqa: E402

__all__ = ["Jax", "jax", "jnp"]


def _same(x: Any, shape: tuple, dtype: Any) -> Any:
    """``x`` as a strongly typed array of ``shape`` (a while loop's carry keeps its type)."""
    return jnp.broadcast_to(jnp.asarray(x, dtype=dtype), shape)


class Jax(ArrayBackend, xp=jnp):
    """The backend of a traced batch: ``jax.numpy`` arrays, one entry per plant (or 0-d under ``vmap``)."""

    @staticmethod
    def word(c: int) -> Any:
        """A 64-bit constant as a uint64 (a Python int above 2**63 would not parse as int64)."""
        return jnp.uint64(c)

    @staticmethod
    def u64_to_float(x: Any) -> Any:
        return jnp.asarray(x).astype(jnp.float64)

    @staticmethod
    def any(x: Any) -> bool:
        """Always True: a shortcut taken where no row needs a correction is skipped."""
        return True

    @staticmethod
    def all(x: Any) -> bool:
        """Always False: a shortcut taken where every row agrees is skipped."""
        return False

    @staticmethod
    def max_abs(x: Any) -> float:
        """Unknown on traced data: infinite, so the formulas take their general form."""
        return math.inf

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        return jnp.minimum(jnp.maximum(x, lo), hi)

    @staticmethod
    def div(a: Any, b: Any) -> Any:
        """``a / b`` with IEEE semantics for ``b = 0``."""
        return jnp.divide(a, b)

    @staticmethod
    def copy(x: Any) -> Any:
        return jnp.asarray(x, dtype=jnp.float64)

    @staticmethod
    def zeros_like(x: Any) -> Any:
        return jnp.zeros(jnp.shape(x))

    @staticmethod
    def observation_vector(entries: Sequence[Any]) -> Any:
        """The entries of one observation (0-d) or a batch's (1-D) as float32, on the last axis."""
        shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in entries))
        return jnp.stack([jnp.broadcast_to(x, shape) for x in entries], axis=-1).astype(jnp.float32)

    # -- running a function on some rows: every row, masked --------------------------
    @staticmethod
    def on_rows(mask: Any, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: Any) -> Any:
        """``fn(P, *args, Jax)`` where ``mask``, else ``base`` (every row computed)."""
        return jnp.where(mask, fn(P, *args, Jax), base)

    @staticmethod
    def patch(mask: Any, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: tuple, float_rows: int = 0) -> Any:
        """The tuple ``fn(P, *args, Jax)`` where ``mask``, else ``base``."""
        res = fn(P, *args, Jax)
        return tuple(jnp.where(mask, r, b) for r, b in zip(res, base, strict=True))

    @staticmethod
    def solve(body: Callable[..., Any], P: Any, args: tuple, state: tuple, bound: int, failure: str) -> tuple:
        """``state, done, result = body(P, args, state, Jax)`` in a ``lax.while_loop`` until every row is done.

        Rows that are done keep their state and result; the loop ends when all are, or
        after ``bound`` passes, where the rows still going get NaN (``failure`` is what
        numpy would raise).
        """
        state0, done0, res0 = body(P, args, state, Jax)
        shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in (*state0, done0, *res0)))

        def typed(st: tuple, done: Any, res: tuple) -> tuple:
            return (
                tuple(_same(x, shape, jnp.float64) for x in st),
                _same(done, shape, bool),
                tuple(_same(x, shape, jnp.float64) for x in res),
            )

        def cond(carry: tuple) -> Any:
            i, _, done, _ = carry
            return (i < bound) & jnp.logical_not(jnp.all(done))

        def step(carry: tuple) -> tuple:
            i, st, done, out = carry
            new, d, res = typed(*body(P, args, st, Jax))
            st = tuple(jnp.where(done, a, b) for a, b in zip(st, new, strict=True))
            out = tuple(jnp.where(done, o, r) for o, r in zip(out, res, strict=True))
            return i + 1, st, done | d, out

        st, done, out = typed(state0, done0, res0)
        _, _, done, out = lax.while_loop(cond, step, (jnp.int32(1), st, done, out))
        return tuple(jnp.where(done, o, jnp.nan) for o in out)
