"""RoboGrammar's tasks: the terrain a robot walks on, the objective it is scored by, MPPI's horizon.

Transcribed from RoboGrammar's ``examples/design_search/tasks.py`` (as
vendored in the study's repository, ``other_repos/RoboGrammar``; line numbers
below are that file's), with upstream's class names as the task names. Every
task is a ``ForwardSpeedTask`` (tasks.py:5-44): time step 1/240, 16 physics
steps per control step, 128 control steps, a result bound of 10, no noise
(force and torque std 0), and RoboGrammar's ``DotProductObjective``
(core/src/optim.cpp:262-287): per physics step, the base link's x axis dotted
with ``direction``, its y axis (up) with ``up`` and its linear velocity with
``velocity``. Upstream's tasks weight only the x component of the direction
and velocity and the y component of up, so those three numbers are all a task
keeps here.

Terrain pieces are RoboGrammar ``Prop``\\s (core/include/robot_design/prop.h):
static boxes given by half extents and a centre, and one heightfield; each
has its own friction (0.5, the frozen lake's 0.05), combined with a link's as
Bullet does (their product). A task's geometry is drawn with NumPy's legacy
``RandomState(seed)`` exactly as upstream draws it (seed 0, as
``design_search.py`` builds a task), so it is upstream's to the last bit.
Each task is built only on request and cached.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import numpy as np

PROP_FRICTION = 0.5  # every Prop of tasks.py but the frozen lake's


@dataclass(frozen=True)
class Box:
    """A static box prop: ``half_extents`` and ``centre`` in the world (y up), its ``friction``."""

    half_extents: tuple[float, float, float]
    centre: tuple[float, float, float]
    friction: float = PROP_FRICTION


@dataclass(frozen=True)
class Heightfield:
    """A static heightfield prop as Bullet's ``btHeightfieldTerrainShape`` builds it (core/src/sim.cpp:193-208).

    ``heights`` (rows along x, columns along z) are in [0, 1]; the field spans
    ``2 x half_extents`` centred on ``centre``, so a height h stands at
    y = centre_y + (h - 0.5) x 2 x half_extents_y (Bullet centres the shape on
    the middle of its [0, 1] height range and scales y by 2 x half_extents_y).
    """

    half_extents: tuple[float, float, float]
    centre: tuple[float, float, float]
    heights: np.ndarray = field(repr=False)
    friction: float = PROP_FRICTION

    def height_at(self, row: int, column: int) -> float:
        """World y of the grid point (row along x, column along z)."""
        return self.centre[1] + (float(self.heights[row, column]) - 0.5) * 2.0 * self.half_extents[1]


@dataclass(frozen=True)
class Objective:
    """``DotProductObjective``'s weights: base x axis . (direction, 0, 0) + y axis . (0, up, 0) + velocity . (velocity, 0, 0)."""

    direction: float = -2.0  # tasks.py:19-21, the ForwardSpeedTask defaults
    up: float = 2.0
    velocity: float = 2.0


@dataclass(frozen=True)
class Task:
    """One task: its terrain, objective and MPPI horizon, and whether its ground is the plane y = 0."""

    name: str
    boxes: tuple[Box, ...]
    heightfield: Heightfield | None = None
    objective: Objective = Objective()
    horizon: int = 16  # control steps MPPI plans ahead (tasks.py:6; the wall tasks: 32)
    flat: bool = False  # the ground is y = 0 wherever the robot can walk (the renderer's checker lies on it)


_STUDY_WEIGHTS = Objective()  # ForwardSpeedTask's
_NEW_WEIGHTS = Objective(direction=-1.0, up=1.0, velocity=8.0)  # tasks.py:232-234 and the other New* tasks


def _ground(half_x: float = 20.0) -> Box:
    """The floor slab most tasks stand on: top at y = 0."""
    return Box((half_x, 1.0, 10.0), (0.0, -1.0, 0.0))


def _platforms(x_min: float, x_max: float, edges_min: np.ndarray, edges_max: np.ndarray):
    """Centres and half widths of the platforms between consecutive edges (tasks.py:81-85, 111-115)."""
    lows = np.concatenate(([x_min], edges_min))
    highs = np.concatenate((edges_max, [x_max]))
    return 0.5 * (lows + highs), 0.5 * (highs - lows)


def flat_terrain() -> Task:
    """FlatTerrainTask (tasks.py:40-52): a 80 m slab, top at y = 0."""
    return Task("FlatTerrainTask", (Box((40.0, 1.0, 10.0), (0.0, -1.0, 0.0)),), flat=True)


def ridged_terrain() -> Task:
    """RidgedTerrainTask (tasks.py:54-72): 20 ridges about 1 m apart, the i-th 2 (i + 1) cm above the ground."""
    rng = np.random.RandomState(0)
    bumps = tuple(Box((0.1, 0.2, 10.0), (rng.normal(0.5, 0.1) + i, -0.2 + 0.02 * (i + 1), 0.0)) for i in range(20))
    return Task("RidgedTerrainTask", (_ground(), *bumps))


def _gap_terrain(name: str, centres_step: float, jitter: float, widths, dy: Callable, objective: Objective) -> Task:
    """The gap tasks' shared construction: platforms between gaps over a floor 1 m below (tasks.py:74-101)."""
    x_min, x_max = -20.0, 20.0
    rng = np.random.RandomState(0)
    gaps = np.arange(0.5, x_max, centres_step)
    gaps += rng.normal(0.0, jitter, size=gaps.shape)
    gap_widths = widths(rng, len(gaps))
    centres, half_widths = _platforms(x_min, x_max, gaps + 0.5 * gap_widths, gaps - 0.5 * gap_widths)
    rng = np.random.RandomState(0)  # add_terrain draws again from a fresh RandomState(seed)
    platforms = tuple(
        Box((half, 1.0, 10.0), (x, -1.0 + dy(rng, i), 0.0)) for i, (x, half) in enumerate(zip(centres, half_widths))
    )
    floor = Box((0.5 * (x_max - x_min), 1.0, 10.0), (0.5 * (x_min + x_max), -2.0, 0.0))
    return Task(name, (*platforms, floor), objective=objective)


def gap_terrain() -> Task:
    """GapTerrainTask (tasks.py:74-101): gaps 0.1 to 0.5 m wide every metre, platforms at jittered heights."""
    return _gap_terrain(
        "GapTerrainTask",
        1.0,
        0.1,
        lambda rng, n: np.linspace(0.1, 0.5, num=n),
        lambda rng, i: rng.normal(0.0, 0.01 * i),
        _STUDY_WEIGHTS,
    )


def new_gap_terrain() -> Task:
    """NewGapTerrainTask (tasks.py:276-311): gaps every 0.7 m, widening from 6-12 cm to 20-40 cm, level platforms."""

    def widths(rng: np.random.RandomState, n: int) -> np.ndarray:
        out = np.zeros(n)
        for i in range(n):
            out[i] = rng.uniform(min(0.06 * (i + 1), 0.2), min(0.12 * (i + 1), 0.4))
        return out

    return _gap_terrain(
        "NewGapTerrainTask", 0.7, 0.05, widths, lambda rng, i: 0.0, Objective(direction=-1.0, up=1.0, velocity=3.0)
    )


def stepped_terrain() -> Task:
    """SteppedTerrainTask (tasks.py:103-125): 0.5 m platforms, each a random step up or down from the last."""
    x_min, x_max = -20.0, 20.0
    rng = np.random.RandomState(0)
    edges = np.arange(0.0, x_max, 0.5)
    edges += rng.normal(0.0, 0.1, size=edges.shape)
    centres, half_widths = _platforms(x_min, x_max, edges, edges)
    rng = np.random.RandomState(0)
    boxes, y = [], -1.0
    for i, (x, half) in enumerate(zip(centres, half_widths)):
        boxes.append(Box((half, 1.0, 10.0), (x, y, 0.0)))
        y += rng.normal(0.0, min(0.015 * i, 0.1))
    return Task("SteppedTerrainTask", tuple(boxes))


def _stairs(name: str, centres_y: Callable, objective: Objective = _STUDY_WEIGHTS, shift: float = 0.5) -> Task:
    """The New*Stepped tasks: 0.3 m treads on 10 m tall boxes, the first one's top at y = 0 (tasks.py:313-436).

    ``centres_y(n)`` gives the boxes' centre heights as upstream computes them
    (the same floating-point operations, so the same bits).
    """
    x_min, x_max = -20.0, 20.0
    edges = np.arange(0.0, x_max, 0.3)
    centres, half_widths = _platforms(x_min, x_max, edges, edges)
    boxes = tuple(
        Box((half, 5.0, 10.0), (shift + x, y, 0.0)) for x, half, y in zip(centres, half_widths, centres_y(len(centres)))
    )
    return Task(name, boxes, objective=objective)


def _random_stairs(n: int) -> list[float]:
    """NewSteppedTerrainTask3's heights (tasks.py:397-403): each tread rises by uniform(0, min(0.02 i, 0.1))."""
    rng = np.random.RandomState(0)
    centres, y = [], -5.0
    for i in range(n):
        centres.append(y)
        y += rng.uniform(0.0, min(0.02 * i, 0.1))
    return centres


def new_stepped_terrain(k: int) -> Task:
    """NewSteppedTerrainTask1-4 (tasks.py:313-436): regular stairs rising 7, 5 or 10 cm a tread, or random ones."""
    if k == 1:
        return _stairs("NewSteppedTerrainTask1", lambda n: [-5.0 + i * 0.07 for i in range(n)])
    if k == 2:
        return _stairs("NewSteppedTerrainTask2", lambda n: [-5.0 + i * 0.05 for i in range(n)])
    if k == 3:
        return _stairs("NewSteppedTerrainTask3", _random_stairs, shift=0.0)
    return _stairs("NewSteppedTerrainTask4", lambda n: [-5.0 + i * 0.1 for i in range(n)], objective=_NEW_WEIGHTS)


def _walls(name: str, wall_half_z: float, place: Callable, objective: Objective) -> Task:
    """Ten walls to go around between two side walls 2 m apart, MPPI planning 32 steps (tasks.py:127-153)."""
    side = ((20.0, 0.5, 0.05), (0.0, 0.0, 1.0)), ((20.0, 0.5, 0.05), (0.0, 0.0, -1.0))
    rng = np.random.RandomState(0)
    walls = tuple(Box((0.05, 0.5, wall_half_z), place(rng, i)) for i in range(10))
    return Task(name, (_ground(), *(Box(*s) for s in side), *walls), objective=objective, horizon=32)


def wall_terrain() -> Task:
    """WallTerrainTask (tasks.py:127-153): 0.5 m wide walls every 2 m, alternating sides, jittered."""
    return _walls(
        "WallTerrainTask",
        0.25,
        lambda rng, i: (rng.normal(2.0 * i + 0.5, 0.1), 0.0, rng.normal(i % 2 - 0.5, 0.1)),
        _STUDY_WEIGHTS,
    )


def new_wall_terrain() -> Task:
    """NewWallTerrainTask (tasks.py:438-466): 0.9 m wide walls every 1.5 m, alternating sides, regular."""
    return _walls("NewWallTerrainTask", 0.45, lambda rng, i: (1.5 * i + 0.5, 0.0, i % 2 - 0.5), _NEW_WEIGHTS)


def frozen_lake() -> Task:
    """FrozenLakeTask (tasks.py:155-169): the flat slab (40 m) with friction 0.05."""
    return Task("FrozenLakeTask", (Box((20.0, 1.0, 10.0), (0.0, -1.0, 0.0), friction=0.05),), flat=True)


def hill_terrain() -> Task:
    """HillTerrainTask (tasks.py:171-186): a 97 x 33 heightfield over x in [-10, 50], heights -0.5 to 0 m."""
    rng = np.random.RandomState(0)
    heights = np.clip(rng.normal(0.5, 0.125, size=(97, 33)), 0.0, 1.0)
    return Task("HillTerrainTask", (), heightfield=Heightfield((30.0, 0.25, 10.0), (20.0, -0.25, 0.0), heights))


def new_ridged_terrain() -> Task:
    """NewRidgedTerrainTask (tasks.py:188-210): ridges of random height, the first ones lower."""
    rng = np.random.RandomState(0)
    bumps = tuple(
        Box((0.1, 0.2, 10.0), (rng.normal(0.5, 0.05) + i, -0.2 + rng.uniform(0.06, min(0.20, 0.09 * (i + 1))), 0.0))
        for i in range(20)
    )
    return Task("NewRidgedTerrainTask", (_ground(), *bumps), objective=_NEW_WEIGHTS)


def new_ridged_terrain_2() -> Task:
    """NewRidgedTerrainTask2 (tasks.py:212-244): ridges 6, 12, then 18 cm above the ground."""
    rng = np.random.RandomState(0)
    bumps = tuple(
        Box((0.1, 0.2, 10.0), (rng.normal(0.5, 0.05) + i, -0.2 + (0.06 if i == 0 else 0.12 if i == 1 else 0.18), 0.0))
        for i in range(20)
    )
    return Task("NewRidgedTerrainTask2", (_ground(), *bumps), objective=_NEW_WEIGHTS)


BUILDERS: dict[str, Callable[[], Task]] = {
    "FlatTerrainTask": flat_terrain,
    "RidgedTerrainTask": ridged_terrain,
    "GapTerrainTask": gap_terrain,
    "SteppedTerrainTask": stepped_terrain,
    "WallTerrainTask": wall_terrain,
    "FrozenLakeTask": frozen_lake,
    "HillTerrainTask": hill_terrain,
    "NewRidgedTerrainTask": new_ridged_terrain,
    "NewRidgedTerrainTask2": new_ridged_terrain_2,
    "NewGapTerrainTask": new_gap_terrain,
    "NewSteppedTerrainTask1": lambda: new_stepped_terrain(1),
    "NewSteppedTerrainTask2": lambda: new_stepped_terrain(2),
    "NewSteppedTerrainTask3": lambda: new_stepped_terrain(3),
    "NewSteppedTerrainTask4": lambda: new_stepped_terrain(4),
    "NewWallTerrainTask": new_wall_terrain,
}
DEFAULT_TASK = "FlatTerrainTask"  # the study's


@cache
def task(name: str) -> Task:
    """The task called ``name`` (one of :data:`BUILDERS`), built once per process."""
    return BUILDERS[name]()
