"""What every problem's renderer shares: the render modes, the frame size, and a 2D canvas.

A Gymnasium view made with ``render_mode="rgb_array"`` returns from
``render()`` an ``H x W x 3`` uint8 frame of the simulation's current state,
drawn from the problem's own simulation on the CPU, without a display or a
GPU (workers, CI and most cluster nodes have neither). Each problem's
``render`` module says what it draws; the 2D problems (gym-rem 2D, Evogym)
draw with Pillow on :class:`Canvas`, the 3D ones use their simulator's own
offscreen renderer.

Rendering only reads the simulation's state: a view made to render steps
exactly as one made without (so a replayed controller scores what it scored).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from PIL import Image, ImageDraw

RGB_ARRAY = "rgb_array"
RENDER_MODES = (RGB_ARRAY,)
DEFAULT_SIZE = (480, 320)  # width, height in pixels
MIN_SIDE, MAX_SIDE = 16, 4096
# The 2D problems draw at this multiple of the frame's size and scale down: smooth edges for little cost.
SUPERSAMPLE = 2

Colour = tuple[int, int, int]


def check_render_mode(render_mode: object, modes: Sequence[str] = RENDER_MODES) -> str | None:
    """``render_mode`` if the view supports it (None: it does not render); ValueError naming it otherwise."""
    if render_mode is None or (isinstance(render_mode, str) and render_mode in modes):
        return render_mode
    supported = f"one of {list(modes)}" if modes else "None (this view does not render)"
    raise ValueError(f"render_mode: {render_mode!r} is not supported; it must be {supported} or None")


def check_size(size: object) -> tuple[int, int]:
    """``(width, height)`` in pixels, each a whole number from MIN_SIDE to MAX_SIDE; ValueError otherwise."""
    if (
        not isinstance(size, (tuple, list))
        or len(size) != 2
        or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in size)
        or not all(MIN_SIDE <= v <= MAX_SIDE for v in size)
    ):
        raise ValueError(f"render_size: must be (width, height) in pixels, each {MIN_SIDE} to {MAX_SIDE}, got {size!r}")
    return int(size[0]), int(size[1])


class Canvas:
    """A Pillow image showing a window of a 2D world (y up) ``span`` metres wide around ``centre``.

    Drawn at :data:`SUPERSAMPLE` times the frame's size; :meth:`frame` scales it down.
    """

    def __init__(self, size: tuple[int, int], centre: tuple[float, float], span: float, background: Colour) -> None:
        self.size = size
        self.width, self.height = size[0] * SUPERSAMPLE, size[1] * SUPERSAMPLE
        self.scale = self.width / span  # pixels per metre
        self.centre = (float(centre[0]), float(centre[1]))
        self.image = Image.new("RGB", (self.width, self.height), background)
        self.draw = ImageDraw.Draw(self.image)

    @property
    def x_range(self) -> tuple[float, float]:
        """The world x at the frame's left and right edges."""
        half = self.width / 2 / self.scale
        return self.centre[0] - half, self.centre[0] + half

    @property
    def y_range(self) -> tuple[float, float]:
        """The world y at the frame's bottom and top edges."""
        half = self.height / 2 / self.scale
        return self.centre[1] - half, self.centre[1] + half

    def pixels(self, points: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
        """World points as pixel coordinates."""
        cx, cy, s, w, h = *self.centre, self.scale, self.width / 2, self.height / 2
        return [((x - cx) * s + w, h - (y - cy) * s) for x, y in points]

    def length(self, metres: float) -> float:
        return metres * self.scale

    def polygon(self, points: Iterable[Sequence[float]], fill: Colour, outline: Colour | None = None) -> None:
        width = max(1, round(SUPERSAMPLE)) if outline is not None else 0
        self.draw.polygon(self.pixels(points), fill=fill, outline=outline, width=width)

    def circle(self, centre: Sequence[float], radius: float, fill: Colour, outline: Colour | None = None) -> None:
        (x, y), r = self.pixels([centre])[0], self.length(radius)
        width = max(1, round(SUPERSAMPLE)) if outline is not None else 0
        self.draw.ellipse((x - r, y - r, x + r, y + r), fill=fill, outline=outline, width=width)

    def line(self, points: Iterable[Sequence[float]], fill: Colour, width: float = 1.0) -> None:
        self.draw.line(self.pixels(points), fill=fill, width=max(1, round(width * SUPERSAMPLE)))

    def marks(self, spacing: float, fill: Colour, horizontal: bool = False) -> None:
        """Thin lines across the frame at every multiple of ``spacing`` metres in view, vertical (and
        horizontal if asked): a grid that shows the camera move."""
        low, high = self.x_range
        for k in range(int(np.floor(low / spacing)), int(np.ceil(high / spacing)) + 1):
            x = self.pixels([(k * spacing, 0.0)])[0][0]
            self.draw.line([(x, 0), (x, self.height)], fill=fill, width=SUPERSAMPLE)
        if horizontal:
            low, high = self.y_range
            for k in range(int(np.floor(low / spacing)), int(np.ceil(high / spacing)) + 1):
                y = self.pixels([(0.0, k * spacing)])[0][1]
                self.draw.line([(0, y), (self.width, y)], fill=fill, width=SUPERSAMPLE)

    def frame(self) -> np.ndarray:
        """The picture as an ``H x W x 3`` uint8 array at the frame's size."""
        image = self.image.resize(self.size, Image.Resampling.BOX) if SUPERSAMPLE != 1 else self.image
        return np.asarray(image, dtype=np.uint8).copy()
