"""A frame of a gym-rem 3D world: pybullet's own software renderer for the robot, the camera following the root.

``getCameraImage`` with ``ER_TINY_RENDERER`` draws the multibody from the
client itself (DIRECT mode, no display, no OpenGL), link by link as
simulated: pybullet gives every link without a visual shape (the problem
builds collision boxes only) a visual of its collision box. :func:`paint`
colours them once per built robot, with ``changeVisualShape``, which
touches nothing of the physics: the root module red, cubes blue, servos
amber (plate and body alike). It also makes the plane's visual transparent,
which TinyRenderer then skips: rasterising a 30 m plane across the frame
cost five times the robot. The ground is drawn here instead, where each
background pixel's ray meets z = 0 (the plane's top, up to its 0.5 mm): a
0.1 m checker fading into the distance, and a dark dot at the origin, from
which the fitness (the root's horizontal distance) is measured, so the
motion shows though the camera follows the root. The camera looks at the
root from 0.8 m, 30 degrees above the ground, from behind and to the side.

On an arena (:mod:`.arena`) pybullet's own visual of the heightfield (every
grid point, its default checker texture stretched over the whole arena) cost
ten times the robot, so :func:`paint` hides it too and adds a mesh through
every 4th grid point of the same surface (:func:`~coopt.envs.rem3d.arena.surface`),
with normals for TinyRenderer's shading, as a body with no collision shape
(it takes no part in the physics). The checker is then drawn only where a
ray misses the arena (beyond its 7.7 m square).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pybullet as pb

from coopt.envs.rem3d.arena import ARENAS, STUDY_TASK, surface
from coopt.envs.rem3d.assembly import SHAPES, Assembly
from coopt.envs.rem3d.world import Robot

DISTANCE = 0.8  # metres from the camera to the root
YAW = math.radians(-60.0)  # the camera's direction from the root, about z from +x
PITCH = math.radians(30.0)  # above the ground
FIELD_OF_VIEW = 50.0  # degrees, vertical
NEAR, FAR = 0.02, 20.0
ROOT = (0.82, 0.33, 0.25, 1.0)
KIND_COLOURS = {"rect": (0.33, 0.5, 0.8, 1.0), "servo": (0.91, 0.67, 0.22, 1.0)}
HIDDEN = (1.0, 1.0, 1.0, 0.0)
LIGHT = (0.4, -0.6, 1.0)
TILE = 0.1  # metres, the ground's checker
FADE = 4.0  # metres: the checker's contrast halves about every 2.8 m
LIGHT_TILE, DARK_TILE, FAR_GROUND = (
    np.array([236.0, 236, 232]),
    np.array([196.0, 198, 196]),
    np.array([216.0, 217, 214]),
)
SKY = np.array([222, 234, 246], dtype=np.uint8)
ORIGIN = np.array([60, 60, 60], dtype=np.uint8)
ORIGIN_RADIUS = 0.02
TERRAIN = (0.86, 0.86, 0.83, 1.0)
MESH_STRIDE = 4  # grid points: a 128 x 128 mesh of a 512 x 512 heightmap, 46 ms a 480 x 320 frame


def paint(robot: Robot, assembly: Assembly, task: str = STUDY_TASK) -> None:
    """Colour every link of a freshly built ``robot`` by its module's kind and hide the plane, or on an
    arena give its ground a visual (visuals only)."""
    client = robot.client
    for serial in range(pb.getNumBodies(physicsClientId=client)):  # the plane, or the arena's own visual
        ground = pb.getBodyUniqueId(serial, physicsClientId=client)
        if ground != robot.body:
            pb.changeVisualShape(ground, -1, rgbaColor=HIDDEN, physicsClientId=client)
    if task in ARENAS:
        vertices, normals, indices = _terrain_mesh(task)
        visual = pb.createVisualShape(
            pb.GEOM_MESH, vertices=vertices, normals=normals, indices=indices, rgbaColor=TERRAIN, physicsClientId=client
        )
        pb.createMultiBody(0.0, -1, visual, physicsClientId=client)
    for link, part in enumerate(assembly.links):
        colour = ROOT if link == 0 else KIND_COLOURS[SHAPES[part.shape].kind]
        pb.changeVisualShape(robot.body, link - 1, rgbaColor=colour, physicsClientId=client)


@lru_cache(maxsize=4)
def _terrain_mesh(task: str) -> tuple[list, list, list]:
    """Vertices, normals and triangle indices through every ``MESH_STRIDE``-th point of the arena's surface."""
    x, y, z = surface(task)
    rows, columns = np.arange(0, len(y), MESH_STRIDE), np.arange(0, len(x), MESH_STRIDE)
    heights = z[np.ix_(rows, columns)]
    gx, gy = np.meshgrid(x[columns], y[rows])
    dz_dy, dz_dx = np.gradient(heights, y[rows], x[columns])
    normals = np.stack([-dz_dx, -dz_dy, np.ones_like(heights)], axis=-1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    n = len(columns)
    corner = np.arange((len(rows) - 1) * n).reshape(len(rows) - 1, n)[:, :-1].ravel()
    triangles = np.stack([corner, corner + 1, corner + n + 1, corner, corner + n + 1, corner + n], axis=1)
    vertices = np.stack([gx, gy, heights], axis=-1).reshape(-1, 3)
    return vertices.tolist(), normals.reshape(-1, 3).tolist(), triangles.ravel().tolist()


def draw(robot: Robot, size: tuple[int, int]) -> np.ndarray:
    """The client's current state seen from behind the root, as an ``H x W x 3`` uint8 frame of ``size``."""
    width, height = size
    (x, y, z), _ = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    target = np.array([x, y, max(z, 0.0)])
    eye = target - DISTANCE * _forward()
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), [0.0, 0.0, 1.0], physicsClientId=robot.client)
    projection = pb.computeProjectionMatrixFOV(FIELD_OF_VIEW, width / height, NEAR, FAR, physicsClientId=robot.client)
    _, _, rgba, _, segmentation = pb.getCameraImage(
        width,
        height,
        view,
        projection,
        lightDirection=LIGHT,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=robot.client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    background = np.asarray(segmentation).reshape(height, width) < 0
    return np.where(background[:, :, None], _ground(eye, size), rgb)


def _forward() -> np.ndarray:
    """The camera's viewing direction (a unit vector)."""
    return -np.array([math.cos(PITCH) * math.cos(YAW), math.cos(PITCH) * math.sin(YAW), math.sin(PITCH)])


@lru_cache(maxsize=8)
def _rays(size: tuple[int, int]) -> np.ndarray:
    """``(H, W, 3)``: the direction through each pixel's centre, for the camera's fixed orientation."""
    width, height = size
    forward = _forward()
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(math.radians(FIELD_OF_VIEW) / 2)
    across = ((2.0 * np.arange(width) + 1.0) / width - 1.0) * half * width / height
    down = (1.0 - (2.0 * np.arange(height) + 1.0) / height) * half
    return forward + across[None, :, None] * right + down[:, None, None] * up


def _ground(eye: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The background seen from ``eye``: the checkered ground where a pixel's ray meets z = 0, sky above."""
    rays = _rays(size)
    falling = rays[:, :, 2] < 0.0
    reach = np.where(falling, -eye[2] / np.where(falling, rays[:, :, 2], -1.0), 0.0)
    gx, gy = eye[0] + reach * rays[:, :, 0], eye[1] + reach * rays[:, :, 1]
    dark = ((np.floor(gx / TILE) + np.floor(gy / TILE)) % 2 == 1)[:, :, None]
    contrast = np.exp(-reach / FADE)[:, :, None]
    ground = FAR_GROUND + contrast * (np.where(dark, DARK_TILE, LIGHT_TILE) - FAR_GROUND)
    picture = np.where(falling[:, :, None], ground.astype(np.uint8), SKY)
    picture[falling & (np.hypot(gx, gy) < ORIGIN_RADIUS)] = ORIGIN
    return picture
