"""gym-rem 3D's tasks: the flat ModularLocomotion3D and the four arenas built from heightmaps.

gym-rem registers five 3D envs (gym_rem/__init__.py:9-18, other_repos/jorgenrem in
the study's repository); the study ran the flat one. The four others are the
same env (robot, motors, reward, time step) on a ``PNGTerrain``
(gym_rem/envs/abstract_three.py:21-28): a pybullet heightfield loaded from a
PNG with a mesh scale and an optional position, transcribed in :data:`ARENAS`
from gym_rem/envs/three/colosseum.py:12-13, ripple.py:12-13, ditch.py:12-14 and
square_ditch.py:16-18.

How upstream loads it, and so how coopt does (abstract_three.py:62-96,
148-250): the robot is spawned and its modules pruned against the flat plane
as on ModularLocomotion3D (so the same genome builds the same body on every
task), then the heightfield is created and placed at the arena's position,
and the plane is removed; nothing moves the robot, so it starts at the flat
task's spawn whatever the terrain under it. The plane's lateral friction of
0.9 (line 113) is set on the plane only, so the terrain keeps pybullet's
default friction.

What pybullet makes of the PNG (checked by ray casts in tests/test_rem3d_arenas.py):
the red channel of pixel (row j, column w - 1 - i) over 255 is the height of
grid point (i, j); the grid is centred on the body's origin, point (i, j) at
x = (i - (w - 1) / 2) sx, y = (j - (h - 1) / 2) sy, and the heights are
centred too, z = (height - (lowest + highest) / 2) sz, before the arena's
position is added. The four heightmaps are 512 x 512 (7.67 m across at
0.015 m a pixel).

The heightmaps are the study's files, which carry no licence, so coopt
ships none of them: ``scripts/fetch_gym_rem_heightmaps.py`` fetches them at
the study's commit into ``.cache/gym-rem/heightmaps`` (or the folder
``COOPT_GYM_REM_HEIGHTMAPS`` names), and a spec naming an arena whose file is
missing is refused at the door, saying so.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import pybullet as pb
from PIL import Image

Task = Literal[
    "ModularLocomotion3D-v0",
    "ModularColosseum3D-v0",
    "ModularRipple3D-v0",
    "ModularDitch3D-v0",
    "ModularSquareDitch3D-v0",
]
TASKS: tuple[str, ...] = get_args(Task)
STUDY_TASK = "ModularLocomotion3D-v0"
HEIGHTMAPS_VARIABLE = "COOPT_GYM_REM_HEIGHTMAPS"
DEFAULT_HEIGHTMAPS = Path(__file__).resolve().parents[2] / ".cache" / "gym-rem" / "heightmaps"


@dataclass(frozen=True)
class Arena:
    """A ``PNGTerrain``: the heightmap's file name, pybullet's mesh scale (x, y, z) and the body's position."""

    heightmap: str
    scale: tuple[float, float, float]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)


ARENAS: dict[str, Arena] = {
    "ModularColosseum3D-v0": Arena("custom1.png", (0.015, 0.015, 0.1)),
    "ModularRipple3D-v0": Arena("custom3.png", (0.015, 0.015, 0.1)),
    "ModularDitch3D-v0": Arena("ditch2.png", (0.015, 0.015, 0.1), (0.0, 0.0, -0.035)),
    "ModularSquareDitch3D-v0": Arena("square_ditch.png", (0.015, 0.015, 0.18), (0.0, 0.0, -0.045)),
}


def heightmaps() -> Path:
    """The folder the heightmaps are read from."""
    return Path(os.environ.get(HEIGHTMAPS_VARIABLE) or DEFAULT_HEIGHTMAPS)


def heightmap_path(task: str) -> Path:
    return heightmaps() / ARENAS[task].heightmap


def missing_heightmap(task: str) -> str | None:
    """Why ``task`` cannot be built here (its heightmap is not there), or None."""
    if task not in ARENAS or heightmap_path(task).is_file():
        return None
    return (
        f"{task} needs gym-rem's heightmap {heightmap_path(task)}, which is not there; fetch it with"
        f" scripts/fetch_gym_rem_heightmaps.py (or point {HEIGHTMAPS_VARIABLE} at a folder holding it)"
    )


def load_arena(client: int, task: str) -> int:
    """``task``'s heightfield in ``client``, as gym-rem's ``load_terrain`` makes it; its body id."""
    arena = ARENAS[task]
    shape = pb.createCollisionShape(
        pb.GEOM_HEIGHTFIELD, meshScale=arena.scale, fileName=str(heightmap_path(task)), physicsClientId=client
    )
    if shape < 0:
        raise RuntimeError(f"pybullet could not load the heightmap {heightmap_path(task)}")
    terrain = pb.createMultiBody(0.0, shape, physicsClientId=client)
    pb.resetBasePositionAndOrientation(terrain, arena.position, (0.0, 0.0, 0.0, 1.0), physicsClientId=client)
    return terrain


def surface(task: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``task``'s ground as pybullet builds it from the PNG (see the module's docstring): the grid
    points' x (per column i), y (per row j) and heights z[j, i], in world metres."""
    arena = ARENAS[task]
    red = np.asarray(Image.open(heightmap_path(task)).convert("RGB"))[..., 0].astype(float) / 255.0
    rows, columns = red.shape
    height = red[:, ::-1]  # grid point (i, j) is pixel (j, w - 1 - i)
    z = (height - (height.min() + height.max()) / 2.0) * arena.scale[2] + arena.position[2]
    x = (np.arange(columns) - (columns - 1) / 2.0) * arena.scale[0] + arena.position[0]
    y = (np.arange(rows) - (rows - 1) / 2.0) * arena.scale[1] + arena.position[1]
    return x, y, z
