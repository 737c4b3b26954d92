"""Where each module of a design sits when the robot is spawned, and which modules exist.

Frames follow upstream gym_rem2D: a module's body x axis runs along a
rectangle's width, its y axis along the height. Only rectangles have sites
(see :mod:`.design`). Each site has a rotation ``theta`` relative to its
parent (``Standard2D.get_global_position_of_connection_site``,
morph/simple_module.py): ``top`` 0, ``left`` ``-angle``, ``right`` ``+angle``
(the ``Connection`` enum's x sign), where ``angle`` is the parent's angle gene.
With the prototype angle pi/2 ``left`` is at the +x side, ``right`` at -x.

The site is where the ray from the parent's centre at ``theta + pi/2`` (from
the parent's x axis) leaves the rectangle, on the nearer of its edges. The child is turned by
``theta`` (so its +y axis points along the ray) and touches the site with the
middle of its bottom edge (a circle with its rim). The joint sits at the site.
Its angle counts from the spawn pose: upstream's ``create_joint``
(module_utility.py:19-31) leaves ``referenceAngle`` out, so pybox2d's
``revoluteJointDef`` sets it to ``bodyB.angle - bodyA.angle`` at creation
(Box2D_joints.i, b2RevoluteJointDef's ``__init__``). So every joint starts at
angle 0, its +-pi/2 limits and the controller's targets are relative to the
pose it spawned in, and ``rest_angle`` (= ``theta`` up to rounding) is that
reference angle.

Spawn (``Modular2D.create_component``): the root at (5, TERRAIN_HEIGHT + 2)
= (5, 7), angle 0. A module whose centre is less than its reach above
TERRAIN_HEIGHT (the rectangle's full diagonal, the circle's radius) is not
built, and neither is anything below it (``create`` returns no component;
``create_robot`` skips children of a parent without one). Such modules stay in
the design and keep their place in the visit order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from coopt.envs.base import Design
from coopt.envs.rem2d.design import iter_modules
from coopt.envs.rem2d.terrain import TERRAIN_HEIGHT

SPAWN = (5.0, TERRAIN_HEIGHT + 2.0)
# The x sign of each site's rotation (the Connection enum's first component).
SITE_SIGN: dict[str, float] = {"left": -1.0, "right": 1.0, "top": 0.0}


@dataclass(frozen=True)
class Placement:
    """One module at spawn, in world coordinates.

    ``anchor_parent`` / ``anchor_child`` are the joint's position in the
    parent's and the child's body frames; ``rest_angle`` the child's angle
    minus the parent's at spawn (the joint's reference angle). The root has ``parent`` -1 and no joint. Sizes the shape does not
    have (a circle's width and height, a rectangle's radius) are 0.
    ``expressed`` is False for a module upstream does not build.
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
    expressed: bool

    def half_extents(self) -> tuple[float, float]:
        """Half width and half height of the module's axis-aligned bounding box."""
        if self.shape == "circle":
            return self.radius, self.radius
        c, s = abs(math.cos(self.angle)), abs(math.sin(self.angle))
        return (self.width * c + self.height * s) / 2, (self.width * s + self.height * c) / 2

    def reach(self) -> float:
        """Upstream's spawn test distance: the rectangle's full diagonal or the circle's radius."""
        if self.shape == "circle":
            return self.radius
        return math.sqrt(math.pow(self.width, 2) + math.pow(self.height, 2))  # simple_module.py:268, not hypot


def site_rotation(module: dict, site: str) -> float:
    """The rotation ``theta`` of a child at ``site`` relative to its (rectangle) parent ``module``."""
    return SITE_SIGN[site] * module["angle"]


def _site_distance(module: dict, ray: float) -> float:
    """How far from the rectangle's centre the ray at ``ray`` (from its x axis) leaves it.

    Written as upstream computes it (simple_module.py:164-192): the hit on the
    top/bottom edges and on the side edges as vectors, 10000 for an edge the
    ray is parallel to, the shorter one wins. The arithmetic is upstream's too,
    so the Box2D engine's spawn poses round to the same float32 values.
    """
    width, height = module["width"], module["height"]
    if 2 * math.sin(ray) == 0:
        to_top = math.sqrt(math.pow(10000, 2) + math.pow(10000, 2))
    else:
        to_top = math.sqrt(math.pow((height * math.cos(ray)) / (2 * math.sin(ray)), 2) + math.pow(height / 2, 2))
    if 2 * math.cos(ray) == 0:
        to_side = math.sqrt(math.pow(10000, 2) + math.pow(10000, 2))
    else:
        to_side = math.sqrt(math.pow(width / 2, 2) + math.pow((width * math.sin(ray)) / (2 * math.cos(ray)), 2))
    return to_side if to_side < to_top else to_top


def _bottom(module: dict) -> float:
    """Distance from the module's centre to the point that touches its site."""
    return module["radius"] if module["shape"] == "circle" else module["height"] / 2


def _distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.sqrt(math.pow(a[0] - b[0], 2) + math.pow(a[1] - b[1], 2))


# A module's pose as built: the engine may round it (Box2D stores float32).
Pose = tuple[tuple[float, float], float]
Realise = Callable[[int, "Placement"], Pose]


def layout(design: Design, realise: Realise | None = None) -> list[Placement]:
    """Placements of a validated design's modules in visit order.

    Each child is placed from its parent's pose *as built*: ``realise(index,
    placement)`` builds a module that will be built and returns the pose the
    engine actually gave it (upstream reads its Box2D bodies back,
    simple_module.py:184-186, module_utility.py:9-17). Without ``realise`` the
    pose is the placement's own.
    """
    placements: list[Placement] = []
    modules: list[dict] = []
    poses: list[Pose] = []
    for visit in iter_modules(design):
        module = visit.module
        sizes = (module.get("width", 0.0), module.get("height", 0.0), module.get("radius", 0.0))
        if visit.parent < 0:
            site_world, orientation, theta = None, 0.0, 0.0
            position, angle, expressed = SPAWN, 0.0, True
        else:
            (parent_x, parent_y), parent_angle = poses[visit.parent]
            theta = site_rotation(modules[visit.parent], visit.site)
            ray = theta + math.pi / 2
            distance = _site_distance(modules[visit.parent], ray)
            site_world = (
                math.cos(parent_angle + ray) * distance + parent_x,
                math.sin(parent_angle + ray) * distance + parent_y,
            )
            orientation = parent_angle + ray - math.pi / 2
            bottom = _bottom(module)
            position = (
                math.cos(orientation + math.pi / 2) * bottom + site_world[0],
                math.sin(orientation + math.pi / 2) * bottom + site_world[1],
            )
            angle, expressed = orientation, placements[visit.parent].expressed
        placement = Placement(
            module["shape"], *sizes, position, angle, visit.parent, (0.0, 0.0), (0.0, 0.0), theta, expressed
        )
        if placement.position[1] - placement.reach() < TERRAIN_HEIGHT:
            placement = replace(placement, expressed=False)
        pose = realise(visit.index, placement) if realise is not None and placement.expressed else (position, angle)
        if site_world is not None:
            parent_pose = poses[visit.parent]
            placement = replace(
                placement,
                anchor_parent=_anchor_parent(site_world, orientation, parent_pose),
                anchor_child=_anchor_child(site_world, orientation, pose),
                rest_angle=pose[1] - parent_pose[1],
            )
        placements.append(placement)
        modules.append(module)
        poses.append(pose)
    return placements


def _anchor_parent(site: tuple[float, float], orientation: float, parent: Pose) -> tuple[float, float]:
    """The site in the parent's frame, as upstream's ``create_joint`` computes it (module_utility.py:9-12)."""
    (x, y), angle = parent
    distance = _distance(site, (x, y))
    return math.cos(orientation - angle + math.pi / 2) * distance, math.sin(
        orientation - angle + math.pi / 2
    ) * distance


def _anchor_child(site: tuple[float, float], orientation: float, child: Pose) -> tuple[float, float]:
    """The site in the child's frame (module_utility.py:14-17): straight below its centre."""
    (x, y), angle = child
    distance = _distance(site, (x, y))
    return math.cos(angle - orientation - math.pi / 2) * distance, math.sin(
        angle - orientation - math.pi / 2
    ) * distance
