"""Three backends for one set of formulas: Python floats for one plant, numpy for a batch, and
``jax.numpy`` under ``jit``.

Every formula of the simulator (:mod:`~halfquad_gym.dynamics`, :mod:`~halfquad_gym.sensors`,
the reward in :mod:`~halfquad_gym.task`) is written once, against the small set of
operations below, and runs on any backend:

* :class:`Floats` works on Python floats with :mod:`math`: the single environment's
  fast path, free of numpy's per-call cost;
* :class:`Arrays` works on 1-D numpy arrays: the vector environment, one call for all
  plants;
* :class:`~halfquad_gym.backend_jax.Jax`, in :mod:`~halfquad_gym.backend_jax` (the
  ``jax`` extra), is :class:`ArrayBackend` on ``jax.numpy``: the JAX environment.

Besides elementwise operations, every backend knows how to run a function on *some*
rows only (:meth:`Arrays.on_rows`, :meth:`Arrays.patch`), and to iterate until every row is done
(:meth:`Arrays.solve`): the
event solvers of the dynamics need it, and on floats it is a plain ``if``.

The backends agree to a few ulp, not bit for bit: numpy's SIMD kernels
(``exp``, ``expm1``, ``log1p``) may differ from libm by an ulp on some CPUs, and XLA's
from both.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["Floats", "ArrayBackend", "Arrays", "Backend", "backend_of"]


class Floats:
    """The backend of one plant: Python floats and :mod:`math`."""

    inf = math.inf
    exp = staticmethod(math.exp)
    expm1 = staticmethod(math.expm1)
    log = staticmethod(math.log)
    log1p = staticmethod(math.log1p)
    sqrt = staticmethod(math.sqrt)
    cos = staticmethod(math.cos)
    u64_to_float = staticmethod(float)
    tanh = staticmethod(math.tanh)
    copysign = staticmethod(math.copysign)
    isfinite = staticmethod(math.isfinite)
    abs = staticmethod(abs)
    minimum = staticmethod(min)
    maximum = staticmethod(max)

    @staticmethod
    def take(table: np.ndarray, i: int) -> float:
        """Entry ``i`` of a numpy table, as a float."""
        return table.item(i)

    @staticmethod
    def u64(x: int) -> int:
        """``x`` modulo 2**64 (unsigned 64-bit arithmetic on Python ints)."""
        return x & 0xFFFFFFFFFFFFFFFF

    @staticmethod
    def word(c: int) -> int:
        """A 64-bit constant, as this backend's unsigned words take it."""
        return c

    @staticmethod
    def rint(x: float) -> float:
        """Nearest integer, half to even (as ``np.rint``)."""
        return float(round(x))

    @staticmethod
    def where(c: Any, a: Any, b: Any) -> Any:
        return a if c else b

    @staticmethod
    def sign(x: float) -> float:
        return float((x > 0.0) - (x < 0.0))

    @staticmethod
    def not_(x: Any) -> bool:
        return not x

    @staticmethod
    def any(x: Any) -> bool:
        return bool(x)

    @staticmethod
    def all(x: Any) -> bool:
        return bool(x)

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def div(a: float, b: float) -> float:
        """``a / b`` with IEEE semantics for ``b = 0`` (no exception)."""
        if b != 0.0:
            return a / b
        return math.copysign(math.inf, a) if a != 0.0 else math.nan

    @staticmethod
    def max_abs(x: float) -> float:
        return abs(x)

    @staticmethod
    def copy(x: Any) -> Any:
        return x

    @staticmethod
    def zeros_like(x: Any) -> float:
        return 0.0

    @staticmethod
    def observation_vector(entries: Sequence[Any]) -> np.ndarray:
        """The entries of one observation as a float32 vector."""
        return np.array(entries, dtype=np.float32)

    # -- running a function on some rows: on floats, an ``if`` ----------------------
    @staticmethod
    def on_rows(mask: Any, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: Any) -> Any:
        """``fn(P, *args, Floats)`` where ``mask``, else ``base``."""
        return fn(P, *args, Floats) if mask else base

    @staticmethod
    def patch(mask: Any, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: tuple, float_rows: int = 0) -> Any:
        """The tuple ``fn(P, *args, Floats)`` where ``mask``, else ``base``."""
        return fn(P, *args, Floats) if mask else base

    @staticmethod
    def solve(body: Callable[..., Any], P: Any, args: tuple, state: tuple, bound: int, failure: str) -> tuple:
        """Run ``state, done, result = body(P, args, state, Floats)`` until done; returns the result.

        Raises ``RuntimeError(failure)`` if it is not done after ``bound`` passes.
        """
        for _ in range(bound):
            state, done, result = body(P, args, state, Floats)
            if done:
                return result
        raise RuntimeError(failure)


#: The elementwise operations an array backend takes from its array module, by the same names.
_ELEMENTWISE = (
    "exp",
    "expm1",
    "log",
    "log1p",
    "tanh",
    "copysign",
    "isfinite",
    "abs",
    "minimum",
    "maximum",
    "rint",
    "where",
    "sign",
    "sqrt",
    "cos",
)


class ArrayBackend:
    """What a backend of arrays takes from its array module (numpy or ``jax.numpy``) by name.

    A subclass names its module, as in ``class Arrays(ArrayBackend, xp=np)``, and gets the
    elementwise operations (``exp`` ... ``cos``), ``not_`` (``logical_not``) and ``take`` (a
    table's entries at integer indices) from it, so the backends' tables of operations
    cannot drift apart.
    """

    inf = math.inf

    def __init_subclass__(cls, xp: Any, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for name in _ELEMENTWISE:
            setattr(cls, name, getattr(xp, name))
        setattr(cls, "not_", xp.logical_not)  # noqa: B010  (not a name numpy has)
        setattr(cls, "take", xp.take)  # noqa: B010  (a table's entries at integer indices)

    @staticmethod
    def u64(x: Any) -> Any:
        """``x`` modulo 2**64: uint64 arrays wrap by themselves."""
        return x


class Arrays(ArrayBackend, xp=np):
    """The backend of a batch: 1-D numpy arrays, one entry per plant."""

    @staticmethod
    def word(c: int) -> np.uint64:
        """A 64-bit constant, as this backend's unsigned words take it."""
        return np.uint64(c)

    @staticmethod
    def u64_to_float(x: np.ndarray) -> np.ndarray:
        return x.astype(np.float64)

    # (a float shared by a batch stays a float, so these also take Python scalars;
    # the array methods skip np.any's argument handling)
    @staticmethod
    def any(x: Any) -> bool:
        return bool(x.any()) if isinstance(x, np.ndarray) else bool(x)

    @staticmethod
    def all(x: Any) -> bool:
        return bool(x.all()) if isinstance(x, np.ndarray) else bool(x)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> np.ndarray:
        # two ufuncs into one new array: cheaper than np.clip on small arrays
        r = np.maximum(x, lo)
        return np.minimum(r, hi, out=r)

    @staticmethod
    def div(a: Any, b: Any) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.divide(a, b)

    @staticmethod
    def max_abs(x: np.ndarray) -> float:
        return float(np.abs(x).max(initial=0.0))

    @staticmethod
    def copy(x: np.ndarray) -> np.ndarray:
        return np.array(x, dtype=float, copy=True)

    @staticmethod
    def zeros_like(x: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(x))

    @staticmethod
    def observation_vector(entries: Sequence[Any]) -> np.ndarray:
        """The entries of a batch's observations (one array of rows each) as a float32 ``(n, len)`` array."""
        n = max(np.size(x) for x in entries)
        obs = np.empty((n, len(entries)), dtype=np.float32)
        # each column from a contiguous float64 array: a ufunc writing a strided float32
        # column directly is slower than this one cast
        for j, col in enumerate(entries):
            obs[:, j] = col
        return obs

    # -- running a function on some rows ------------------------------------------
    @staticmethod
    def on_rows(mask: np.ndarray, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: Any) -> np.ndarray:
        """``fn`` on the rows of ``mask`` (coefficients ``P.take(rows)``), ``base`` elsewhere."""
        out = np.array(np.broadcast_to(base, np.shape(mask)), dtype=float)
        i = mask.nonzero()[0]  # 1-D: flatnonzero's ravel is not needed
        if i.size:
            out[i] = fn(P.take(i), *(a[i] for a in args), Arrays)
        return out

    @staticmethod
    def patch(
        mask: np.ndarray, fn: Callable[..., Any], P: Any, args: Sequence[Any], base: tuple, float_rows: int = 0
    ) -> tuple:
        """Overwrite the rows of ``mask`` in the arrays ``base`` with the tuple that ``fn`` returns.

        Up to ``float_rows`` rows are solved one by one on :class:`Floats` (cheaper than
        numpy's per-call cost for so few), more in one call on :class:`Arrays`.
        """
        i = mask.nonzero()[0]
        if i.size == 0:
            return base
        if i.size <= float_rows:
            for j in i.tolist():
                res = fn(P.row(j), *(a[j].item() for a in args), Floats)
                for o, r in zip(base, res, strict=True):
                    o[j] = r
            return base
        res = fn(P.take(i), *(a[i] for a in args), Arrays)
        for o, r in zip(base, res, strict=True):
            o[i] = r
        return base

    @staticmethod
    def solve(body: Callable[..., Any], P: Any, args: tuple, state: tuple, bound: int, failure: str) -> tuple:
        """Iterate ``state, done, result = body(P, args, state, Arrays)`` row by row until every row is done.

        A row that is done leaves the batch with its ``result``: the next passes run on the
        rows still going (their coefficients ``P.take``, their ``args`` and ``state``).
        Raises ``RuntimeError(failure)`` if some row is not done after ``bound`` passes.
        """
        outs: tuple | None = None
        rows = np.arange(np.size(state[0]))
        for _ in range(bound):
            state, done, result = body(P, args, state, Arrays)
            if outs is None:
                outs = tuple(np.empty(rows.size) for _ in result)
            if done.any():
                fin = rows[done]
                for o, r in zip(outs, result, strict=True):
                    o[fin] = r[done]
                keep = ~done
                if not keep.any():
                    return outs
                rows = rows[keep]
                P = P.take(keep)
                args = tuple(a[keep] if isinstance(a, np.ndarray) else a for a in args)
                state = tuple(x[keep] for x in state)
        raise RuntimeError(failure)


#: :class:`Floats`, :class:`Arrays` or :class:`~halfquad_gym.backend_jax.Jax`.  Their operations take and
#: return floats or arrays alike (a float coefficient broadcasts against a batch), so the type is left open;
#: the tests run every formula on every backend.
Backend = Any


def backend_of(*values: Any) -> Backend:
    """:class:`Arrays` if any of ``values`` is a numpy array, else :class:`Floats`."""
    return Arrays if any(isinstance(v, np.ndarray) for v in values) else Floats
