"""Frames of the Aero seen from above: body, rotors, reference direction, voltage bar.

Drawing only; the environment passes in the values to show.  Uses pygame, and works
headless for ``rgb_array`` (SDL's dummy video driver).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

__all__ = ["Renderer"]

SIZE = 400


class Renderer:
    """Draws one frame per call; ``human`` shows a window, ``rgb_array`` returns pixels."""

    def __init__(self, mode: str, fps: int = 50) -> None:
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame: pip install 'halfquad_gym[render]'") from exc
        if mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render mode {mode!r}; allowed: 'human', 'rgb_array'")
        self.pg = pygame
        self.mode = mode
        self.fps = fps
        self.surface: Any = None
        self.font: Any = None
        self.window: Any = None
        self.clock: Any = None

    def _open(self) -> None:
        """Surface and font, made on the first frame (and again after :meth:`close`)."""
        if self.surface is None:
            self.pg.font.init()
            self.surface = self.pg.Surface((SIZE, SIZE))
            self.font = self.pg.font.Font(None, 20)

    def draw(
        self, yaw: float, reference: float, voltage: float, voltage_limit: float, time: float
    ) -> np.ndarray | None:
        """Draw the state; returns an ``(H, W, 3)`` uint8 array in ``rgb_array`` mode, None in ``human``."""
        self._open()
        pg = self.pg
        s = self.surface
        s.fill((250, 250, 250))
        c = np.array([SIZE / 2, SIZE / 2 - 20])
        radius = 140

        def at(angle: float, r: float) -> tuple[int, int]:
            # yaw measured counter-clockwise from "up" on screen
            return int(c[0] - r * math.sin(angle)), int(c[1] - r * math.cos(angle))

        pg.draw.circle(s, (220, 220, 220), c.astype(int), radius + 12, 1)
        # reference direction
        pg.draw.line(s, (200, 40, 40), c.astype(int), at(reference, radius + 12), 2)
        # body tube and the two rotors
        p1, p2 = at(yaw, radius * 0.8), at(yaw + math.pi, radius * 0.8)
        pg.draw.line(s, (40, 40, 40), p1, p2, 8)
        for p in (p1, p2):
            pg.draw.circle(s, (60, 110, 200), p, 26, 3)
        pg.draw.circle(s, (40, 40, 40), c.astype(int), 12)
        pg.draw.circle(s, (250, 200, 40), p1, 6)  # front marker
        # voltage bar
        frac = max(-1.0, min(1.0, voltage / voltage_limit))
        x0, y0, w = 40, SIZE - 40, SIZE - 80
        pg.draw.rect(s, (210, 210, 210), (x0, y0, w, 14), 1)
        mid = x0 + w // 2
        colour = (200, 60, 60) if abs(frac) >= 1.0 else (60, 160, 60)
        width = int(frac * w / 2)
        pg.draw.rect(s, colour, (min(mid, mid + width), y0 + 1, abs(width), 12))
        label = f"t = {time:5.2f} s   yaw = {math.degrees(yaw):7.1f} deg   ref = {math.degrees(reference):6.1f} deg"
        s.blit(self.font.render(label, True, (20, 20, 20)), (10, 8))
        s.blit(self.font.render(f"u = {voltage:+5.1f} V", True, (20, 20, 20)), (x0, y0 - 18))
        if self.mode == "human":
            if self.window is None:
                pg.display.init()
                self.window = pg.display.set_mode((SIZE, SIZE))
                pg.display.set_caption("HalfQuadYaw-v1")
                self.clock = pg.time.Clock()
            self.window.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(s)), (1, 0, 2)).copy()

    def close(self) -> None:
        """Close the window, if any; the next frame opens what it needs again."""
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
        if self.surface is not None:
            self.pg.font.quit()
            self.surface = self.font = None
