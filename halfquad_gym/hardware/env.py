"""``HalfQuadYawHardware-v1``: the task on a real Aero, with the device's reset (wait until still, then home)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Unpack

import numpy as np

from ..env import HalfQuadYawEnv
from ..task import ENV_DEFAULTS, EnvKwargs
from .config import AERO2, HardwareConfig
from .plant import HardwarePlant

# ---------------------------------------------------------------------------
# The environment
# ---------------------------------------------------------------------------


class HalfQuadYawHardwareEnv(HalfQuadYawEnv):
    r"""``HalfQuadYawHardware-v1``: ``HalfQuadYaw-v1`` on a real Aero.

    The observation, action, reward and ``info`` are those of ``HalfQuadYaw-v1``
    (:class:`~halfquad_gym.env.HalfQuadYawEnv`), with the measured yaw where the truth is
    unknown (``info["yaw"]`` is the encoder's, and the reward uses it).  It runs in real
    time: each ``step`` holds the voltage for ``dt`` on the device.  ``info`` also holds
    ``missed_deadlines`` (late periods this episode) and ``lateness_s`` (this period's).

    ``reset`` re-arms the card, waits until the yaw is still, brings it to the episode's
    initial yaw with the homing controller (bounded in time and voltage) and waits
    again; it raises :class:`HomingError` if the yaw cannot get there.  At truncation
    the motors are set to 0 V.

    ## Arguments

    ```python
    gym.make("HalfQuadYawHardware-v1", card="quanser_aero2_usb", board="0", dt=0.02,
             schedule="random_steps", episode_seconds=20.0, voltage_limit=None, config=None)
    ```

    * ``card``: the HIL card type, or an open card object such as :class:`SimulatedHIL`.
    * ``board``: the card identifier.
    * ``voltage_limit``: a lower limit than ``config.voltage_limit`` (24 V), V; the
      action 1.0 then means this voltage.
    * ``config``: a :class:`HardwareConfig` (wiring, safety limits, timing).
    * ``profile``: the nominal model (``lab``; a ``*.json`` profile file of this Aero),
      for the homing controller and the observation bounds.
    * ``homing``: a policy with SB3's ``predict`` used by ``reset`` (:class:`HomingServo`
      by default).
    * ``dt``, ``schedule``, ``episode_seconds``, ``render_mode``: as ``HalfQuadYaw-v1``.

    ## Version History

    * v1 (0.2.0): first release, with ``HalfQuadYaw-v1``'s observation and reward (the
      version numbers of the two stay paired).  ``HalfQuadYawHardware-v0`` is not
      registered (Gymnasium's ``DeprecatedEnv`` names v1).
    """

    def __init__(
        self,
        card: Any = AERO2.card_type,
        board: str = "0",
        voltage_limit: float | None = None,
        config: HardwareConfig | None = None,
        homing: Any = None,
        **kwargs: Unpack[EnvKwargs],
    ) -> None:
        own = {"card", "board", "voltage_limit", "config", "homing"}
        unknown = sorted(set(kwargs) - set(ENV_DEFAULTS) - {"reference"})
        if unknown:  # before the card opens, naming this env's keywords as well as the task's
            raise TypeError(f"unknown keyword argument(s) {unknown}; allowed: {sorted(own | set(ENV_DEFAULTS))}")
        if kwargs.get("params") is not None:
            raise ValueError("params is for the simulator; on hardware pass profile (the nominal model) instead")
        cfg = config if config is not None else HardwareConfig()
        changes: dict[str, Any] = {}
        if isinstance(card, str):
            changes.update(card=card, board=str(board))
        if voltage_limit is not None:
            if not (0.0 < float(voltage_limit) <= cfg.voltage_limit):
                raise ValueError(f"voltage_limit={voltage_limit!r} V; allowed (0, {cfg.voltage_limit:g}] V")
            changes["voltage_limit"] = float(voltage_limit)
        cfg = replace(cfg, **changes)
        dt = kwargs.get("dt", 0.02)
        plant = HardwarePlant(
            dt, cfg, card=None if isinstance(card, str) else card, params=kwargs.get("profile", "lab"), homing=homing
        )
        try:
            super().__init__(plant=plant, **kwargs)
        except BaseException:
            plant.close()
            raise
        self.hardware: HardwarePlant = plant

    @property
    def runs_on(self) -> str:
        """Where the episodes run: ``"hardware"``, or ``"simulated-card"`` on a :class:`SimulatedHIL`.

        (0.4 answered this as ``profile``, which is now the nominal model's name, as the ``profile=``
        argument says.)"""
        return "simulated-card" if getattr(self.hardware._card, "simulated", False) else "hardware"

    def _info(self, clipped: bool = False) -> dict[str, Any]:
        info = super()._info(clipped)
        info["missed_deadlines"] = self.hardware.missed_deadlines
        info["lateness_s"] = self.hardware.lateness
        return info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        out = super().step(action)
        if out[3]:  # between episodes the card is parked: nothing reloads the watchdog there
            self.hardware.park()
        return out
