"""How the tests compare floats that two code paths computed: in ulp, with a rule for NaN.

numpy picks its SIMD kernels (exp, expm1, log1p, sums) at run time and by the length of
the array, so the same plant stepped in a batch of 4 and in a batch of 7, or on an
AVX-512 CPU and on an AVX2 one, may round differently by an ulp.  Never compare such
results with ``==``: compare them in ulp of their scale, and let NaN (a metric that does
not apply, such as a sine's overshoot) agree with NaN only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

#: what a record's metric may differ by between two paths whose yaw agrees to an ulp or two: IAE sums
#: 1000 periods of an error of that size, and the overshoot and the steady-state error subtract two
#: yaws of up to about 100 deg, so they carry a yaw's ulp up to about 60 ulp of their own scale
#: (measured: IAE 19, PO 60, e_ss 29 between a batch of 52 and one of 91 on an AVX-512 CPU).  A real
#: difference (another noise stream, an event one period later) is larger by orders of magnitude.
RECORD_ULPS = 256


def scaled_ulps(a: object, b: object) -> float:
    """The largest difference, in ulp of ``max(|x|, 1)``: absolute near 0, relative beyond 1.

    NaN agrees with NaN (0 ulp) and with nothing else (infinitely many).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a, b = np.broadcast_arrays(a, b)
    both_nan = np.isnan(a) & np.isnan(b)
    if np.any(np.isnan(a) != np.isnan(b)):
        return math.inf
    same = both_nan | (a == b)  # equal infinities too
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1.0)
    with np.errstate(invalid="ignore"):
        ulps = np.where(same, 0.0, np.abs(a - b) / np.spacing(np.where(np.isfinite(scale), scale, 1.0)))
    return float(np.max(ulps, initial=0.0))


def assert_record_agrees(
    a: Mapping[str, Any], b: Mapping[str, Any], max_ulps: float = RECORD_ULPS, ignore: Iterable[str] = ()
) -> None:
    """Two records of one test: the same keys, the same text, flags and counts, floats within ``max_ulps``
    (``ignore``: keys whose values may differ, such as the name of the profile that ran it)."""
    assert a.keys() == b.keys(), (sorted(a), sorted(b))
    skip = set(ignore)
    for k, va in a.items():
        vb = b[k]
        if k in skip:
            continue
        if isinstance(va, float) or isinstance(vb, float):
            ulps = scaled_ulps(va, vb)
            assert ulps <= max_ulps, f"{a.get('test')} draw {a.get('draw')} {k}: {va!r} vs {vb!r} ({ulps} ulp)"
        else:
            assert va == vb, f"{a.get('test')} draw {a.get('draw')} {k}: {va!r} vs {vb!r}"


def assert_records_agree(
    a: Iterable[Mapping[str, Any]], b: Iterable[Mapping[str, Any]], max_ulps: float = RECORD_ULPS
) -> int:
    """Two lists of records, row by row (:func:`assert_record_agrees`); returns how many rows."""
    a, b = list(a), list(b)
    assert len(a) == len(b), (len(a), len(b))
    for ra, rb in zip(a, b, strict=True):
        assert_record_agrees(ra, rb, max_ulps)
    return len(a)
