"""Headless drawing of a world state into an RGB array, with numpy alone (no display, no GL).

Colours follow the paper's Fig. 10: the robot is green while approaching, blue while pushing
(teal while re-approaching), the object red; the goal square is yellow. The picture depends on
the state alone, so the same state always gives the same pixels. ``HumanWindow`` shows frames
in a pygame window (the optional ``render`` extra).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pushenv.physics import PhysicsParams

PIXELS_PER_MM = 2.0
MARGIN_MM = 10.0
BACKGROUND = (255, 255, 255)
OUTSIDE = (225, 225, 225)
GOAL = (250, 220, 90)
OBJECT = (220, 40, 40)
HEADING = (20, 20, 20)
MODE_COLOURS = {0: (40, 170, 60), 1: (40, 80, 220), 2: (30, 150, 160)}  # approach, push, repush


class Canvas:
    """An RGB image of the workspace with drawing primitives in world millimetres (y up)."""

    def __init__(self, params: PhysicsParams) -> None:
        self.params = params
        side = int(round((params.workspace_size + 2 * MARGIN_MM) * PIXELS_PER_MM))
        self.image = np.empty((side, side, 3), dtype=np.uint8)
        self.image[:] = OUTSIDE
        # Pixel centres in world coordinates.
        coords = (np.arange(side) + 0.5) / PIXELS_PER_MM - MARGIN_MM
        self.wx = coords[None, :]
        self.wy = coords[::-1][:, None]
        inside = (self.wx >= 0) & (self.wx <= params.workspace_size)
        inside = inside & (self.wy >= 0) & (self.wy <= params.workspace_size)
        self.image[inside] = BACKGROUND

    def rect(self, cx: float, cy: float, half: float, colour: tuple[int, int, int]) -> None:
        mask = (np.abs(self.wx - cx) <= half) & (np.abs(self.wy - cy) <= half)
        self.image[mask] = colour

    def disk(self, cx: float, cy: float, radius: float, colour: tuple[int, int, int]) -> None:
        mask = (self.wx - cx) ** 2 + (self.wy - cy) ** 2 <= radius**2
        self.image[mask] = colour

    def segment(self, x0: float, y0: float, x1: float, y1: float, width: float, colour: tuple[int, int, int]) -> None:
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy or 1.0
        t = np.clip(((self.wx - x0) * dx + (self.wy - y0) * dy) / length2, 0.0, 1.0)
        mask = (self.wx - x0 - t * dx) ** 2 + (self.wy - y0 - t * dy) ** 2 <= (0.5 * width) ** 2
        self.image[mask] = colour


def draw_state(
    robot: tuple[float, float, float],
    obj: tuple[float, float],
    goal: tuple[float, float],
    mode: int,
    params: PhysicsParams,
) -> np.ndarray:
    """RGB uint8 image (H, W, 3) of one world state."""
    canvas = Canvas(params)
    canvas.rect(goal[0], goal[1], 0.5 * params.goal_size, GOAL)
    x, y, theta = robot
    canvas.disk(x, y, params.robot_radius, MODE_COLOURS.get(mode, MODE_COLOURS[0]))
    tip = 0.9 * params.robot_radius
    canvas.segment(x, y, x + tip * math.cos(theta), y + tip * math.sin(theta), 3.0, HEADING)
    canvas.disk(obj[0], obj[1], params.object_radius, OBJECT)
    return canvas.image


class HumanWindow:
    """A pygame window that shows frames; pygame is imported only when one is opened."""

    def __init__(self, fps: int) -> None:
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the optional extra
            raise ImportError('render_mode="human" needs pygame: pip install "pushenv[render]"') from exc
        self._pygame: Any = pygame
        self._fps = fps
        self._screen: Any = None
        self._clock = pygame.time.Clock()

    def show(self, frame: np.ndarray) -> None:
        pygame = self._pygame
        if self._screen is None:
            pygame.display.init()
            pygame.display.set_caption("pushenv")
            self._screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self._fps)

    def close(self) -> None:
        if self._screen is not None:
            self._pygame.display.quit()
            self._screen = None
