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


Polygon = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Terrain:
    """The ground polyline (vertex ``i`` at ``(i * TERRAIN_STEP, heights[i])``) and any obstacles on it.

    ``obstacles`` are the hardcore terrain's static polygons (stumps, the
    walls of pits, stair treads), in the order upstream creates them.
    """

    heights: tuple[float, ...]
    obstacles: tuple[Polygon, ...] = ()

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


GRASS, STUMP, PIT, STAIRS, STATES = range(5)  # upstream's terrain states


def make_terrain(seed: int, hardcore: bool = False) -> Terrain:
    """The terrain for ``seed``: upstream's generator (``Modular2DEnv._generate_terrain``, lines 199-318).

    Upstream's state machine, line for line: grass is the damped random walk;
    every 5-9 points the walk pauses for one point, and with ``hardcore``
    (upstream's ``Modular2DEnv.hardcore``, BipedalWalkerHardcore's obstacles;
    false in the study) it then turns into a stump (a 1-2 step square on the
    ground), a pit (the ground drops 4 steps for 3-4 points between two
    walls) or stairs (3-4 steps of 4 points, up or down), drawn from the same
    generator in the same order. The study's terrain (not hardcore) draws
    only the walk's perturbations and the grass counters.
    """
    rng = study_random_state(seed)
    step = TERRAIN_STEP
    state, oneshot = GRASS, False
    velocity = 0.0
    y = original_y = TERRAIN_HEIGHT
    counter = TERRAIN_STARTPAD
    stair_height = stair_width = stair_steps = 0
    heights: list[float] = []
    obstacles: list[Polygon] = []
    for i in range(TERRAIN_POINTS):
        x = i * step
        if state == GRASS and not oneshot:
            velocity = 0.5 * velocity + 0.01 * float(np.sign(TERRAIN_HEIGHT - y))
            if i > TERRAIN_STARTPAD:
                width = MAX_PERTURBANCE / TERRAIN_POINTS * i
                velocity += float(rng.uniform(-width, width)) / SCALE
            y += velocity
        elif state == PIT and oneshot:
            counter = int(rng.randint(3, 5))
            wall = ((x, y), (x + step, y), (x + step, y - 4 * step), (x, y - 4 * step))
            obstacles += [wall, tuple((px + step * counter, py) for px, py in wall)]
            counter += 2
            original_y = y
        elif state == PIT:
            y = original_y
            if counter > 1:
                y -= 4 * step
        elif state == STUMP and oneshot:
            counter = int(rng.randint(1, 3))
            size = counter * step
            obstacles.append(((x, y), (x + size, y), (x + size, y + size), (x, y + size)))
        elif state == STAIRS and oneshot:
            stair_height = +1 if rng.rand() > 0.5 else -1
            stair_width = int(rng.randint(4, 5))
            stair_steps = int(rng.randint(3, 5))
            original_y = y
            for s in range(stair_steps):
                left, right = x + s * stair_width * step, x + (1 + s) * stair_width * step
                top, bottom = y + s * stair_height * step, y + (-1 + s * stair_height) * step
                obstacles.append(((left, top), (right, top), (right, bottom), (left, bottom)))
            counter = stair_steps * stair_width
        elif state == STAIRS:
            n = (stair_steps * stair_width - counter - stair_height) / stair_width
            y = original_y + (n * stair_height) * step
        oneshot = False
        heights.append(y)
        counter -= 1
        if counter == 0:
            counter = int(rng.randint(TERRAIN_GRASS // 2, TERRAIN_GRASS))
            state = int(rng.randint(1, STATES)) if state == GRASS and hardcore else GRASS
            oneshot = True
    return Terrain(tuple(heights), tuple(obstacles))
