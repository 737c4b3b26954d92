"""The rough terrain of gym-rem 2D: BipedalWalker's grass profile.

Upstream (``Modular2DEnv._generate_terrain``, non-hardcore) builds 200 points
14/30 apart starting at height 5 (VIEWPORT_H / SCALE / 4), joined by 199 edge
segments. The height follows a damped random walk whose velocity is pulled
back towards 5 and, past the first 20 points (the start pad), kicked by a
uniform perturbation whose width grows linearly with the point index - so the
ground is flat under the spawn point and rougher the further a robot walks.
Every few points (5-9, drawn at random) the height pauses for one point, as
upstream's grass counter does.

Upstream draws from gym's ``np_random``; here a ``numpy`` Generator seeded by
the problem's terrain seed, so the profile is fixed and identical everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

SCALE = 30.0
TERRAIN_STEP = 14 / SCALE
TERRAIN_POINTS = 200
TERRAIN_HEIGHT = 600 / SCALE / 4
TERRAIN_STARTPAD = 20
TERRAIN_GRASS = 10
MAX_PERTURBANCE = 24


@dataclass(frozen=True)
class Terrain:
    """The ground polyline: vertex ``i`` is at ``(i * TERRAIN_STEP, heights[i])``."""

    heights: tuple[float, ...]

    @cached_property
    def points(self) -> list[tuple[float, float]]:
        return [(i * TERRAIN_STEP, y) for i, y in enumerate(self.heights)]

    @property
    def x_end(self) -> float:
        return (len(self.heights) - 1) * TERRAIN_STEP

    def height_at(self, x: float) -> float:
        """Ground height at ``x`` (which must lie on the terrain)."""
        i = min(int(x / TERRAIN_STEP), len(self.heights) - 2)
        t = x / TERRAIN_STEP - i
        return self.heights[i] * (1 - t) + self.heights[i + 1] * t

    def max_height(self, x_low: float, x_high: float) -> float | None:
        """Highest ground over ``[x_low, x_high]``; None where there is no ground."""
        x_low, x_high = max(x_low, 0.0), min(x_high, self.x_end)
        if x_low > x_high:
            return None
        inner = self.heights[math.ceil(x_low / TERRAIN_STEP) : math.floor(x_high / TERRAIN_STEP) + 1]
        return max(self.height_at(x_low), self.height_at(x_high), *inner)


def make_terrain(seed: int) -> Terrain:
    """The terrain for ``seed``: upstream's generator, non-hardcore (grass only)."""
    rng = np.random.default_rng(seed)
    heights = []
    velocity = 0.0
    y = TERRAIN_HEIGHT
    counter = TERRAIN_STARTPAD
    pause = False
    for i in range(TERRAIN_POINTS):
        if not pause:
            velocity = 0.5 * velocity + 0.01 * float(np.sign(TERRAIN_HEIGHT - y))
            if i > TERRAIN_STARTPAD:
                width = MAX_PERTURBANCE / TERRAIN_POINTS * i
                velocity += float(rng.uniform(-width, width)) / SCALE
            y += velocity
        pause = False
        heights.append(y)
        counter -= 1
        if counter == 0:
            counter = int(rng.integers(TERRAIN_GRASS // 2, TERRAIN_GRASS))
            pause = True
    return Terrain(tuple(heights))
