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
middle of its bottom edge (a circle with its rim). The joint sits at the site;
joint angle = child angle - parent angle (Box2D referenceAngle 0), so a joint
starts at ``theta``, possibly beyond its +-pi/2 limit (which then pulls it in).

Spawn (``Modular2D.create_component``): the root at (5, TERRAIN_HEIGHT + 2)
= (5, 7), angle 0. A module whose centre is less than its reach above
TERRAIN_HEIGHT (the rectangle's full diagonal, the circle's radius) is not
built, and neither is anything below it (``create`` returns no component;
``create_robot`` skips children of a parent without one). Such modules stay in
the design and keep their place in the visit order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from envs.base import Design
from envs.rem2d.design import iter_modules
from envs.rem2d.terrain import TERRAIN_HEIGHT

SPAWN = (5.0, TERRAIN_HEIGHT + 2.0)
# The x sign of each site's rotation (the Connection enum's first component).
SITE_SIGN: dict[str, float] = {"left": -1.0, "right": 1.0, "top": 0.0}


@dataclass(frozen=True)
class Placement:
    """One module at spawn, in world coordinates.

    ``anchor_parent`` / ``anchor_child`` are the joint's position in the
    parent's and the child's body frames; ``rest_angle`` the joint angle at
    spawn. The root has ``parent`` -1 and no joint. Sizes the shape does not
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
        return self.radius if self.shape == "circle" else math.hypot(self.width, self.height)


def _rotate(v: tuple[float, float], angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    return c * v[0] - s * v[1], s * v[0] + c * v[1]


def site_rotation(module: dict, site: str) -> float:
    """The rotation ``theta`` of a child at ``site`` relative to its (rectangle) parent ``module``."""
    return SITE_SIGN[site] * module["angle"]


def _site_position(module: dict, theta: float) -> tuple[float, float]:
    """The site at rotation ``theta`` in the rectangle's own frame."""
    ray = theta + math.pi / 2
    # Upstream takes 10000 for an edge the ray is parallel to.
    to_top = module["height"] / (2 * abs(math.sin(ray))) if math.sin(ray) != 0 else 10000.0
    to_side = module["width"] / (2 * abs(math.cos(ray))) if math.cos(ray) != 0 else 10000.0
    distance = min(to_top, to_side)
    return distance * math.cos(ray), distance * math.sin(ray)


def _bottom(module: dict) -> float:
    """Distance from the module's centre to the point that touches its site."""
    return module["radius"] if module["shape"] == "circle" else module["height"] / 2


def layout(design: Design) -> list[Placement]:
    """Placements of a validated design's modules in visit order."""
    placements: list[Placement] = []
    modules: list[dict] = []
    for visit in iter_modules(design):
        module = visit.module
        sizes = (module.get("width", 0.0), module.get("height", 0.0), module.get("radius", 0.0))
        if visit.parent < 0:
            placement = Placement(module["shape"], *sizes, SPAWN, 0.0, -1, (0.0, 0.0), (0.0, 0.0), 0.0, True)
        else:
            parent, parent_module = placements[visit.parent], modules[visit.parent]
            theta = site_rotation(parent_module, visit.site)
            site_local = _site_position(parent_module, theta)
            site_world = _rotate(site_local, parent.angle)
            angle = parent.angle + theta
            to_centre = _rotate((0.0, _bottom(module)), angle)
            position = (
                parent.position[0] + site_world[0] + to_centre[0],
                parent.position[1] + site_world[1] + to_centre[1],
            )
            placement = Placement(
                module["shape"], *sizes, position, angle, visit.parent,
                site_local, (0.0, -_bottom(module)), theta, parent.expressed,
            )
        if placement.position[1] - placement.reach() < TERRAIN_HEIGHT:
            placement = Placement(**{**placement.__dict__, "expressed": False})
        placements.append(placement)
        modules.append(module)
    return placements
