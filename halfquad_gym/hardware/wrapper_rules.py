"""What the simulated card takes from Quanser's wrapper: its error, its codes and its rules for buffers.

Quanser's ``hil.py`` passes every buffer to ``ffi.from_buffer`` and raises ``HILError``
with a negative code; :class:`~halfquad_gym.hardware.simulated.SimulatedHIL` checks the
same, with the functions here, so that code which runs on it runs on the card.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

__all__ = ["SimulatedHILError", "check_buffer", "check_channels", "hold_board", "FORMATS", "UNSUPPORTED_CODES"]


class SimulatedHILError(Exception):
    """What the simulated card raises where Quanser's wrapper raises ``HILError``.

    As the real one: a negative ``error_code``, the message from
    :meth:`get_error_message`, and ``str()`` is only the code.  -431 (a write after a
    watchdog expiry) and -111 (a reader buffer overflow after a host stall) are the
    codes that Quanser's wrapper gave over a stand-in of its C library; the others are
    this card's own.
    """

    def __init__(self, error_code: int, message: str) -> None:
        super().__init__(error_code)
        self.error_code = int(error_code)
        self._message = message

    def get_error_message(self) -> str:
        """The error's message (Quanser: the C library's text for the code)."""
        return self._message

    def __str__(self) -> str:
        return str(self.error_code)


#: the simulated card's error codes
ERR_INVALID, ERR_CLOSED, ERR_OVERFLOW, ERR_EXPIRED, ERR_NOT_OUTPUT, ERR_UNSUPPORTED, ERR_CARD = (
    -7,
    -13,
    -111,
    -431,
    -1055,
    -1056,
    -1057,
)

#: Quanser's codes for "not supported by this particular card" (``quanser.common.ErrorCode``, negated) of the
#: optional configuration calls a card may refuse (``SimulatedHIL(unsupported=...)``)
UNSUPPORTED_CODES = {"set_analog_output_ranges": -461, "set_encoder_quadrature_mode": -467}
#: Quanser's BOARD_IN_USE, negated: a card another process holds
ERR_BOARD_IN_USE = -109


def hold_board(card_type: str, identifier: str) -> Any:
    """Hold the simulated board as a driver holds a card, against every other process and card object.

    An exclusive lock on a file named for the board in the temporary folder: a second
    ``SimulatedHIL(..., exclusive=True)`` on the same board, in this process or another,
    gets Quanser's -109 until the first closes.  Where ``fcntl`` is missing (Windows) no
    lock is taken.
    """
    try:
        import fcntl
    except ImportError:
        return None
    import tempfile

    safe = "".join(c if c.isalnum() else "_" for c in f"{card_type}-{identifier}")
    f = open(os.path.join(tempfile.gettempdir(), f"halfquad-simulated-card-{safe}.lock"), "a")  # noqa: SIM115
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise SimulatedHILError(
            ERR_BOARD_IN_USE,
            "The board is in use by another process and the board-specific "
            "driver does not support multi-process access to the card.",
        ) from None
    return f


#: buffer element types of Quanser's wrapper (``ffi.from_buffer``): memoryview format and numpy dtype
FORMATS = {"uint32": ("I", np.uint32), "float64": ("d", np.float64), "int32": ("i", np.int32), "int8": ("b", np.int8)}


def check_buffer(what: str, buf: Any, kind: str, n: int, *, writable: bool = False) -> np.ndarray:
    """``buf`` as the wrapper's ``ffi.from_buffer`` takes it, checked; a numpy view on it."""
    fmt, dtype = FORMATS[kind]
    try:
        mv = memoryview(buf)
    except TypeError:
        raise TypeError(
            f"{what} must be a buffer of {kind} (numpy dtype {kind}; the wrapper passes it to ffi.from_buffer), "
            f"got {type(buf).__name__}"
        ) from None
    if mv.format != fmt or mv.ndim != 1:
        got = getattr(buf, "dtype", mv.format)
        raise TypeError(f"{what} must be a 1-D buffer of {kind} (numpy dtype {kind}), got {got}")
    if writable and mv.readonly:
        raise TypeError(f"{what} must be writable")
    size = len(mv)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (0 <= n <= size):
        raise SimulatedHILError(ERR_INVALID, f"{what}: {n!r} elements asked of a buffer of {size}")
    return np.frombuffer(mv, dtype=dtype)


def check_channels(what: str, channels: Any, n: int, valid: tuple[int, ...]) -> list[int]:
    if channels is None:
        if n:
            raise SimulatedHILError(ERR_INVALID, f"{what}: no channel array for {n} channels")
        return []
    chs = [int(c) for c in check_buffer(what, channels, "uint32", n)[:n]]
    bad = [c for c in chs if c not in valid]
    if bad:
        raise SimulatedHILError(ERR_INVALID, f"{what}: invalid channel(s) {bad}; the Aero 2 has {list(valid)}")
    return chs
