"""Where each module of a design sits when the robot is spawned (pure geometry).

Frames follow upstream gym_rem2D: a module's body x axis runs along a
rectangle's width, its y axis along the height. Connection sites sit on the
module's boundary: ``left`` at -x, ``right`` at +x, ``top`` at +y (for a circle
at the radius in those directions). A child is turned so that its own +y axis
points away from the site (``left`` +pi/2, ``right`` -pi/2, ``top`` 0 relative
to the parent) and touches the site with the middle of its bottom edge (a
circle with its rim). The joint sits at the site.

Joint angle = child angle - parent angle, with no reference offset, as
upstream's Box2D joints (referenceAngle 0): a ``top`` child starts at 0, side
children start at the +-pi/2 limit. Upstream names the two side sites of
rectangles and circles in opposite directions; here both use one convention,
which only renames sites.

Upstream drops modules that would spawn below the ground; here no module is
dropped - the whole robot is lifted instead (see :func:`spawn_offset`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from envs.base import Design
from envs.rem2d.design import iter_modules
from envs.rem2d.terrain import TERRAIN_HEIGHT, Terrain

SITE_ROTATION: dict[str, float] = {"left": math.pi / 2, "right": -math.pi / 2, "top": 0.0}
SPAWN_X = 5.0
# Upstream spawns the root at TERRAIN_HEIGHT + 2.
SPAWN_Y = TERRAIN_HEIGHT + 2.0
# Minimum gap between the lowest module and the ground below it at spawn.
SPAWN_CLEARANCE = 0.05


@dataclass(frozen=True)
class Placement:
    """One module at spawn, in the robot frame (root at the origin, angle 0).

    ``anchor_parent`` / ``anchor_child`` are the joint's position in the
    parent's and the child's body frames; ``rest_angle`` the joint angle at
    spawn. The root has ``parent`` -1 and no joint. Sizes the shape does
    not have (a circle's width and height, a rectangle's radius) are 0.
    """

    shape: str
    width: float
    height: float
    radius: float
    position: tuple[float, float]
    angle: float
    parent: int
    anchor_parent: tuple[float, float]
    anchor_child: tuple[float, float]
    rest_angle: float

    def half_extents(self) -> tuple[float, float]:
        """Half width and half height of the module's axis-aligned bounding box."""
        if self.shape == "circle":
            return self.radius, self.radius
        c, s = abs(math.cos(self.angle)), abs(math.sin(self.angle))
        return (self.width * c + self.height * s) / 2, (self.width * s + self.height * c) / 2


def _rotate(v: tuple[float, float], angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * v[0] - s * v[1], s * v[0] + c * v[1]


def _site_position(module: Placement, site: str) -> tuple[float, float]:
    """The site in the module's own frame."""
    if module.shape == "circle":
        half_x = half_y = module.radius
    else:
        half_x, half_y = module.width / 2, module.height / 2
    return {"left": (-half_x, 0.0), "right": (half_x, 0.0), "top": (0.0, half_y)}[site]


def _bottom(module: dict) -> float:
    """Distance from the module's centre to the point that touches its site."""
    return module["radius"] if module["shape"] == "circle" else module["height"] / 2


def layout(design: Design) -> list[Placement]:
    """Placements of a validated design's modules in visit (joint) order."""
    placements: list[Placement] = []
    for visit in iter_modules(design):
        module = visit.module
        sizes = (module.get("width", 0.0), module.get("height", 0.0), module.get("radius", 0.0))
        if visit.parent < 0:
            placements.append(Placement(module["shape"], *sizes, (0.0, 0.0), 0.0, -1, (0.0, 0.0), (0.0, 0.0), 0.0))
            continue
        parent = placements[visit.parent]
        site_local = _site_position(parent, visit.site)
        site_world = _rotate(site_local, parent.angle)
        angle = parent.angle + SITE_ROTATION[visit.site]
        to_centre = _rotate((0.0, _bottom(module)), angle)
        position = (
            parent.position[0] + site_world[0] + to_centre[0],
            parent.position[1] + site_world[1] + to_centre[1],
        )
        placements.append(
            Placement(
                module["shape"], *sizes, position, angle, visit.parent,
                site_local, (0.0, -_bottom(module)), SITE_ROTATION[visit.site],
            )
        )
    return placements


def spawn_offset(placements: list[Placement], terrain: Terrain) -> tuple[float, float]:
    """Translation from the robot frame to the world at spawn.

    The root goes to x = 5 and, as upstream, y = 7 (2 above the flat start
    pad); if any module would then be closer than SPAWN_CLEARANCE to the ground
    under it, the whole robot is lifted until none is. Modules past either end
    of the terrain have no ground under them and impose nothing.
    """
    lift = SPAWN_Y
    for placement in placements:
        half_x, half_y = placement.half_extents()
        x = SPAWN_X + placement.position[0]
        ground = terrain.max_height(x - half_x, x + half_x)
        if ground is not None:
            lift = max(lift, ground + SPAWN_CLEARANCE + half_y - placement.position[1])
    return SPAWN_X, lift
