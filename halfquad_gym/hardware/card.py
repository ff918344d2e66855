"""Opening a card through Quanser's HIL API (imported only here, and only when a real card is opened)."""

from __future__ import annotations

from typing import Any

from .config import HIL_INSTALL, HardwareConfig
from .errors import HardwareUnavailable, card_error_text

# ---------------------------------------------------------------------------
# Opening a card
# ---------------------------------------------------------------------------


def _quanser() -> Any:
    """``quanser.hardware``, or :class:`HardwareUnavailable` with the install instructions.

    Two ways to be missing: the package is not installed (``ImportError``), or it is
    but its C runtime (``quanser_runtime``, ``hil``) cannot be loaded, which cffi
    reports as ``OSError``.  Either way no card was opened.
    """
    try:
        import quanser.hardware as qh
    except ImportError:
        raise HardwareUnavailable(HIL_INSTALL) from None
    except OSError as exc:
        raise HardwareUnavailable(
            f"Quanser's Python package is installed, but its C libraries could not be loaded ({exc}). "
            "Install the Quanser SDK itself (it provides the quanser_runtime and hil libraries), not only its "
            "Python wheels. " + HIL_INSTALL.split(". ", 1)[1]
        ) from None
    return qh


def open_card(config: HardwareConfig) -> Any:
    """Open the real card named by ``config`` (``HIL(card, board)``)."""
    qh = _quanser()
    try:
        return qh.HIL(config.card, config.board)
    except qh.HILError as exc:
        hint = (
            "Is Quanser Interactive Labs running with the Aero 2 open, and is the port right?"
            if config.is_virtual
            else "Is the Aero connected and powered, and is the card type right (Aero 2: quanser_aero2_usb, "
            "Aero 1: quanser_aero_usb)?"
        )
        raise RuntimeError(
            f"cannot open the HIL card {config.card!r} board {config.board!r}: {card_error_text(exc)}. {hint}"
        ) from None


class _Constants:
    """The HIL enumerations a plant passes to its card: Quanser's own, or those a stand-in card brings.

    A stand-in (the simulated card) has ``hil_enumerations``, a mapping of these same
    attribute names; Quanser's ``HIL`` has none, and its enumerations come from its SDK.
    """

    def __init__(self, card: Any) -> None:
        own = getattr(card, "hil_enumerations", None)
        if own is not None:
            self.clock0, self.infinite = own["clock0"], own["infinite"]
            self.overflow = dict(own["overflow"])
            self.digital_low, self.quadrature_4x = own["digital_low"], own["quadrature_4x"]
            return
        qh = _quanser()
        from quanser.hardware.enumerations import BufferOverflowMode as B

        self.clock0, self.infinite = qh.Clock.HARDWARE_CLOCK_0, type(card).INFINITE
        self.overflow = {"error": B.ERROR_ON_OVERFLOW, "wait": B.WAIT_ON_OVERFLOW, "overwrite": B.OVERWRITE_ON_OVERFLOW}
        self.digital_low, self.quadrature_4x = qh.DigitalState.LOW, qh.EncoderQuadratureMode.X4
