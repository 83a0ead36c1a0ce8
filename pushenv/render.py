"""Headless drawing of a world state into an RGB array, with numpy alone (no display, no GL).

Colours follow the paper's Fig. 10: the robot is green while approaching, blue while pushing
(teal while re-approaching), the object red; the goal square is yellow. The picture depends on
the state alone, so the same state always gives the same pixels. ``HumanWindow`` shows frames
in a pygame window (the optional ``render`` extra).

A pixel belongs to a shape when its centre does (no antialiasing). The static background is
drawn once per ``PhysicsParams`` and copied; each shape is tested only on the pixels of its
bounding box, so a frame costs a copy of the background and a few small masks.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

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

_PAD = 2  # extra pixels around each bounding box, so that rounding never clips a shape


class _Layout(NamedTuple):
    """What every frame of one ``PhysicsParams`` shares."""

    background: np.ndarray  # uint8 (side, side, 3), read-only
    wx: np.ndarray  # (1, side): world x of each pixel column's centre [mm]
    wy: np.ndarray  # (side, 1): world y of each pixel row's centre, top row first [mm]


@functools.lru_cache(maxsize=16)
def _layout(params: PhysicsParams) -> _Layout:
    side = int(round((params.workspace_size + 2 * MARGIN_MM) * PIXELS_PER_MM))
    coords = (np.arange(side) + 0.5) / PIXELS_PER_MM - MARGIN_MM
    wx = coords[None, :]
    wy = coords[::-1][:, None].copy()
    image = np.empty((side, side, 3), dtype=np.uint8)
    image[:] = OUTSIDE
    inside = (wx >= 0) & (wx <= params.workspace_size)
    inside = inside & (wy >= 0) & (wy <= params.workspace_size)
    image[inside] = BACKGROUND
    for array in (image, wx, wy):
        array.flags.writeable = False
    return _Layout(image, wx, wy)


class Canvas:
    """An RGB image of the workspace with drawing primitives in world millimetres (y up)."""

    def __init__(self, params: PhysicsParams) -> None:
        self.params = params
        layout = _layout(params)
        self.image = layout.background.copy()
        self.wx = layout.wx
        self.wy = layout.wy
        self._side = self.image.shape[0]

    def _box(self, x_lo: float, x_hi: float, y_lo: float, y_hi: float) -> tuple[slice, slice] | None:
        """Rows and columns whose pixel centres may lie in [x_lo, x_hi] x [y_lo, y_hi] [mm], or None."""
        if not (math.isfinite(x_lo) and math.isfinite(x_hi) and math.isfinite(y_lo) and math.isfinite(y_hi)):
            return None
        side = self._side
        # Column i has its centre at x = (i + 0.5) / PIXELS_PER_MM - MARGIN_MM; row j counts from the top.
        c0 = max(0, math.floor((x_lo + MARGIN_MM) * PIXELS_PER_MM - 0.5) - _PAD)
        c1 = min(side, math.ceil((x_hi + MARGIN_MM) * PIXELS_PER_MM - 0.5) + _PAD + 1)
        i0 = max(0, math.floor((y_lo + MARGIN_MM) * PIXELS_PER_MM - 0.5) - _PAD)
        i1 = min(side, math.ceil((y_hi + MARGIN_MM) * PIXELS_PER_MM - 0.5) + _PAD + 1)
        if c0 >= c1 or i0 >= i1:
            return None
        return slice(side - i1, side - i0), slice(c0, c1)

    def _fill(self, box: tuple[slice, slice], mask: np.ndarray, colour: tuple[int, int, int]) -> None:
        block = self.image[box]
        for channel, value in enumerate(colour):  # one 2-D assignment per channel: faster than (k, 3) rows
            block[..., channel][mask] = value

    def rect(self, cx: float, cy: float, half: float, colour: tuple[int, int, int]) -> None:
        box = self._box(cx - half, cx + half, cy - half, cy + half)
        if box is not None:
            rows, cols = box
            mask = (np.abs(self.wx[:, cols] - cx) <= half) & (np.abs(self.wy[rows] - cy) <= half)
            self._fill(box, mask, colour)

    def disk(self, cx: float, cy: float, radius: float, colour: tuple[int, int, int]) -> None:
        box = self._box(cx - radius, cx + radius, cy - radius, cy + radius)
        if box is not None:
            rows, cols = box
            mask = (self.wx[:, cols] - cx) ** 2 + (self.wy[rows] - cy) ** 2 <= radius**2
            self._fill(box, mask, colour)

    def segment(self, x0: float, y0: float, x1: float, y1: float, width: float, colour: tuple[int, int, int]) -> None:
        h = 0.5 * width
        box = self._box(min(x0, x1) - h, max(x0, x1) + h, min(y0, y1) - h, max(y0, y1) + h)
        if box is None:
            return
        rows, cols = box
        wx, wy = self.wx[:, cols], self.wy[rows]
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy or 1.0
        t = np.clip(((wx - x0) * dx + (wy - y0) * dy) / length2, 0.0, 1.0)
        mask = (wx - x0 - t * dx) ** 2 + (wy - y0 - t * dy) ** 2 <= h**2
        self._fill(box, mask, colour)


def draw_state(
    robot: tuple[float, float, float],
    obj: tuple[float, float],
    goal: tuple[float, float],
    mode: int,
    params: PhysicsParams,
) -> np.ndarray:
    """RGB uint8 image (H, W, 3) of one world state (a new array each call)."""
    canvas = Canvas(params)
    canvas.rect(goal[0], goal[1], 0.5 * params.goal_size, GOAL)
    x, y, theta = robot
    canvas.disk(x, y, params.robot_radius, MODE_COLOURS.get(mode, MODE_COLOURS[0]))
    tip = 0.9 * params.robot_radius
    canvas.segment(x, y, x + tip * math.cos(theta), y + tip * math.sin(theta), 3.0, HEADING)
    canvas.disk(obj[0], obj[1], params.object_radius, OBJECT)
    return canvas.image


class HumanWindow:
    """A pygame window that shows frames; pygame is imported only when one is opened.

    pygame has one display per process: every open ``HumanWindow`` draws into it (two human
    envs take turns), and the display closes with the last of them, so closing one env (or the
    env that Gymnasium's ``check_env`` opens and closes) leaves the others showing."""

    _showing = 0  # HumanWindows with the display open, in this process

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
        size = (frame.shape[1], frame.shape[0])
        if self._screen is None or pygame.display.get_surface() is None:
            pygame.display.init()
            pygame.display.set_caption("pushenv")
            screen = pygame.display.set_mode(size)  # counted once it opened: a display that fails holds nothing
            if self._screen is None:
                HumanWindow._showing += 1
            self._screen = screen
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self._fps)

    def close(self) -> None:
        if self._screen is not None:
            self._screen = None
            HumanWindow._showing -= 1
            if HumanWindow._showing == 0:
                self._pygame.display.quit()
