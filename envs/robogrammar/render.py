"""A frame of a RoboGrammar design: MuJoCo's own renderer, offscreen on the CPU, the camera following the base.

MuJoCo draws the model it simulates (every link's capsule, the floor box)
into an offscreen OpenGL framebuffer; the OpenGL is Mesa's software
rasteriser (llvmpipe), so no display and no GPU are needed. The context is
OSMesa (Debian's ``libosmesa6``, which ``scripts/install-render-libs.sh``
installs with the project's set-up) unless ``MUJOCO_GL`` or
``PYOPENGL_PLATFORM`` says ``egl`` (Mesa's EGL, installed too, or a GPU's):
:class:`Renderer` makes its own context of that kind, so it works however
``mujoco`` was imported (``mujoco.Renderer`` takes the kind ``MUJOCO_GL``
named when ``mujoco`` was first imported, by default GLFW, which needs a
display). PyOpenGL binds one platform per process, so a process that
already uses another one cannot render here (the error says which).

Drawn on top of MuJoCo's scene, nothing of which touches the model or the
simulation: the robot's base link red and its other links blue, the
terrain light grey, on a flat task's floor a darker 0.2 m checker (extra
scene geoms, a few millimetres thick, around the base) so the motion shows
though the camera follows the base, and a sky where nothing was drawn. The world is y up
(RoboGrammar's), so the camera is placed here rather than by MuJoCo's free
camera (z up): 1.6 m from the robot's centre of mass, 25 degrees above the
floor, beside and a little behind the robot (it walks towards +x), with a
brighter headlight than MuJoCo's default. Shadows and reflections
are off: with them a frame cost 6 times as much in software.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

DISTANCE = 1.6  # metres from the camera to the robot's centre of mass
ELEVATION = math.radians(25.0)
AZIMUTH = math.radians(-30.0)  # the camera's side of the robot, from +z towards -x
NEAR, FAR = 0.02, 40.0
TILE = 0.2  # metres
TILES = 12  # the checker reaches this many tiles from the base each way
TILE_HEIGHT = 0.001  # half its thickness: it stands on the floor's top, y = 0
FLOOR = (0.86, 0.86, 0.84, 1.0)
DARK_TILE = (0.72, 0.73, 0.72, 1.0)
BASE = (0.82, 0.33, 0.25, 1.0)
LINK = (0.33, 0.5, 0.8, 1.0)
HEADLIGHT_AMBIENT, HEADLIGHT_DIFFUSE = (0.45, 0.45, 0.45), (0.6, 0.6, 0.6)
SKY = np.array([222, 234, 246], dtype=np.uint8)
BACKENDS = ("osmesa", "egl")


def backend() -> str:
    """The OpenGL context kind to render with: the platform PyOpenGL is bound to, else MUJOCO_GL's, else OSMesa."""
    bound = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if bound:
        if bound not in BACKENDS:
            raise RuntimeError(
                f"robogrammar render: PYOPENGL_PLATFORM is {bound!r}; rendering offscreen needs 'osmesa' or 'egl'"
            )
        return bound
    asked = os.environ.get("MUJOCO_GL", "").strip().lower()
    return asked if asked in BACKENDS else "osmesa"


def _gl_context(width: int, height: int):
    if backend() == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    return GLContext(width, height)


class Renderer:
    """Draws states of one model; holds an OpenGL context (free it with :meth:`close`)."""

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int], checker: bool = True) -> None:
        """``checker``: draw the checker on the plane y = 0 (only where that plane is the ground)."""
        self.model, self.size, self.checker = model, size, checker
        width, height = size
        # The offscreen buffer's size is read from the model (visual settings only: no physics).
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self._context = _gl_context(width, height)
        self._context.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + (2 * TILES) ** 2 // 2 + 64)
        self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._data = mujoco.MjData(model)  # its own: the env's data is never touched
        self._camera = mujoco.MjvCamera()
        self._option = mujoco.MjvOption()
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._depth = np.empty((height, width), dtype=np.float32)

    def draw(self, state: np.ndarray, spec: mujoco.mjtState) -> np.ndarray:
        """The physics ``state`` (of kind ``spec``) as an ``H x W x 3`` uint8 frame."""
        model, data, scene = self.model, self._data, self._scene
        self._context.make_current()
        mujoco.mj_setState(model, data, state, spec)
        mujoco.mj_forward(model, data)
        mujoco.mjv_updateScene(model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, scene)
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            scene.flags[flag] = 0
        centre = data.subtree_com[1].copy()  # body 0 is the world, body 1 the robot's base link
        self._colour(scene)
        if self.checker:
            self._checker(scene, centre)
        self._aim(scene, centre)
        width, height = self.size
        viewport = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(viewport, scene, self._mjr)
        mujoco.mjr_readPixels(self._rgb, self._depth, viewport, self._mjr)
        frame = np.flipud(self._rgb).copy()  # OpenGL's rows run bottom up
        frame[np.flipud(self._depth) >= 1.0] = SKY
        return frame

    def _colour(self, scene: mujoco.MjvScene) -> None:
        bodies = self.model.geom_bodyid
        for i in range(scene.ngeom):
            geom = scene.geoms[i]
            if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                body = bodies[geom.objid]
                geom.rgba = FLOOR if body == 0 else BASE if body == 1 else LINK

    def _checker(self, scene: mujoco.MjvScene, centre: np.ndarray) -> None:
        """Dark tiles on the floor around ``centre``: thin boxes added to the scene only."""
        ix, iz = round(centre[0] / TILE), round(centre[2] / TILE)
        size = np.array([TILE / 2, TILE_HEIGHT, TILE / 2])
        rotation = np.eye(3).ravel()
        for i in range(ix - TILES, ix + TILES):
            for k in range(iz - TILES, iz + TILES):
                if (i + k) % 2 or scene.ngeom >= scene.maxgeom:
                    continue
                position = np.array([(i + 0.5) * TILE, TILE_HEIGHT, (k + 0.5) * TILE])
                mujoco.mjv_initGeom(
                    scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, size, position, rotation, DARK_TILE
                )
                scene.ngeom += 1

    def _aim(self, scene: mujoco.MjvScene, centre: np.ndarray) -> None:
        """Point both of the scene's eyes (and the headlight, brightened) at ``centre`` from the y-up camera's place."""
        direction = np.array(
            [math.cos(ELEVATION) * math.sin(AZIMUTH), math.sin(ELEVATION), math.cos(ELEVATION) * math.cos(AZIMUTH)]
        )
        eye = centre + DISTANCE * direction
        forward = -direction
        up = np.array([0.0, 1.0, 0.0]) - math.sin(ELEVATION) * direction
        up /= np.linalg.norm(up)
        for camera in scene.camera:
            shrink = NEAR / camera.frustum_near
            camera.frustum_top *= shrink
            camera.frustum_bottom *= shrink
            camera.frustum_center *= shrink
            camera.frustum_width *= shrink
            camera.frustum_near, camera.frustum_far = NEAR, FAR
            camera.pos, camera.forward, camera.up = eye, forward, up
        for i in range(scene.nlight):
            light = scene.lights[i]
            if light.headlight:
                light.pos, light.dir = eye, forward
                light.ambient, light.diffuse = HEADLIGHT_AMBIENT, HEADLIGHT_DIFFUSE

    def close(self) -> None:
        """Free the OpenGL resources (once)."""
        if self._context is not None:
            self._mjr.free()
            self._context.free()
            self._context = None
