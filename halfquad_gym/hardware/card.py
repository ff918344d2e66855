"""Opening a card through Quanser's HIL API (imported only here, and only when a real card is opened)."""

from __future__ import annotations

from typing import Any

from .config import HIL_INSTALL, HardwareConfig, card_types
from .errors import BOARD_IN_USE, CardUnavailable, HardwareUnavailable, card_error_text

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
        raise open_error(config, exc) from None


def open_error(config: HardwareConfig, exc: BaseException) -> CardUnavailable:
    """Why a card did not open, as a setup error: the card's own message, and what to check.

    Nothing was written to a card that did not open, so the message claims nothing about
    its outputs.  Quanser's "board is in use by another process" (-109) names its cause:
    another program holds the card (another ``halfquad`` run, a QUARC model), and the
    first run goes on undisturbed.
    """
    if getattr(exc, "error_code", None) == BOARD_IN_USE:
        hint = (
            "Another program holds the card (another halfquad run, check or identify, a QUARC model, "
            "Quanser's examples): stop it first, then try again."
        )
    elif config.is_virtual:
        hint = "Is Quanser Interactive Labs running with the Aero 2 open, and is the port right?"
    else:
        hint = f"Is the Aero connected and powered, and is the card type right ({card_types()})?"
    return CardUnavailable(
        f"cannot open the HIL card {config.card!r} board {config.board!r}: {card_error_text(exc).rstrip('.')}. {hint}"
    )


class HILConstants:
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
