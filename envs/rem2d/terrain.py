"""The rough terrain of gym-rem 2D: BipedalWalker's grass profile.

Upstream (``Modular2DEnv._generate_terrain``, non-hardcore) builds 200 points
14/30 apart starting at height 5 (VIEWPORT_H / SCALE / 4), joined by 199 edge
segments. The height follows a damped random walk whose velocity is pulled
back towards 5 and, past the first 20 points (the start pad), kicked by a
uniform perturbation whose width grows linearly with the point index - so the
ground is flat under the spawn point and rougher the further a robot walks.
Every few points (5-9, drawn at random) the height pauses for one point, as
upstream's grass counter does.

Upstream draws from gym's ``np_random`` after ``env.seed(4)`` before every
episode (``REM2D_main.evaluate``). gym's ``seeding.np_random(seed)`` (gym
0.18-0.21, whose ``RandomState`` API the terrain code needs) seeds a legacy
``numpy.random.RandomState`` with the first 8 bytes of ``sha512(str(seed))``
read as a little-endian integer and split into 32-bit words, low word first
(:func:`study_random_state`), so a terrain seed gives upstream's terrain
bit for bit; the study's is seed 4.
"""

from __future__ import annotations

import hashlib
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


def study_random_state(seed: int) -> np.random.RandomState:
    """The generator gym's ``seeding.np_random(seed)`` returns, for an int seed >= 0."""
    value = int.from_bytes(hashlib.sha512(str(seed % 2**64).encode("utf8")).digest()[:8], "little")
    words = []
    while value > 0:
        value, word = divmod(value, 2**32)
        words.append(word)
    return np.random.RandomState(words or [0])


def make_terrain(seed: int) -> Terrain:
    """The terrain for ``seed``: upstream's generator, non-hardcore (grass only)."""
    rng = study_random_state(seed)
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
            counter = int(rng.randint(TERRAIN_GRASS // 2, TERRAIN_GRASS))
            pause = True
    return Terrain(tuple(heights))
