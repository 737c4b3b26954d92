"""From a rem3d genome to the links of one multibody: placement and overlap pruning.

Pure geometry (numpy, no simulator), so pruning can be tested against hand
computed answers and the design search can compare bodies cheaply.

Modules (gym-rem 3D):

- ``rect``: one cube link, 0.061 m, 0.1 kg.
- ``servo``: two 0.0515 x 0.061 x 0.061 m links of 0.0825 kg each, end to end
  along the servo's x axis (0.103 m in all), joined by a revolute joint about
  the servo's z axis through its centre. The first link is fixed to the
  parent; the second one turns and carries the servo's children.

Every module has a frame: its x axis points away from its parent, and its
back face (the one at -x) faces the parent's site across a GAP. A site is a
point on a face and that face's outward normal; a child attached there is
turned so its x axis is the normal (a fixed frame per site, below) and then
by ``rotation`` x 90 degrees about that axis. All rotations are multiples of
90 degrees, so rotation matrices are integer matrices and every box stays
axis-aligned in the world: overlap tests on boxes are exact.

Assembly is breadth first (the genome's visit order): the root is placed
with its lowest face SPAWN_CLEARANCE above the plane (z up, the plane is
z = 0); each next module is kept if none of its boxes reaches below the
plane or overlaps (by more than OVERLAP_TOLERANCE) a box of a module already
kept; otherwise it is left out with its whole subtree, as upstream gym-rem.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from envs.base import Design
from envs.module_tree import count_modules
from envs.rem3d.design import SITES

RECT_SIZE = 0.061
RECT_MASS = 0.1
SERVO_LENGTH = 0.103
SERVO_WIDTH = 0.061
SERVO_LINK_MASS = 0.0825
SERVO_LIMIT = 1.57  # rad either way
SERVO_FORCE = 1.8  # position control force (N m)
SERVO_MAX_VELOCITY = 6.2  # rad/s
# Upstream adds a small fudge between modules and above the plane; 1 mm and
# 2 mm keep faces apart without changing the robot's shape noticeably.
GAP = 0.001
SPAWN_CLEARANCE = 0.002
OVERLAP_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Shape:
    """A link's box: half extents and centre in the link frame, and its mass."""

    half_extents: tuple[float, float, float]
    centre: tuple[float, float, float]
    mass: float
    kind: str  # what the box is made of, for comparing bodies ("rect" or "servo")


_SERVO_HALF = (SERVO_LENGTH / 4, SERVO_WIDTH / 2, SERVO_WIDTH / 2)
SHAPES: dict[str, Shape] = {
    "rect": Shape((RECT_SIZE / 2,) * 3, (0.0, 0.0, 0.0), RECT_MASS, "rect"),
    # Both servo links have their frame at the servo's centre, on the joint axis.
    "servo_base": Shape(_SERVO_HALF, (-SERVO_LENGTH / 4, 0.0, 0.0), SERVO_LINK_MASS, "servo"),
    "servo_arm": Shape(_SERVO_HALF, (SERVO_LENGTH / 4, 0.0, 0.0), SERVO_LINK_MASS, "servo"),
}
MODULE_LINKS: dict[str, tuple[str, ...]] = {"rect": ("rect",), "servo": ("servo_base", "servo_arm")}
# Distance from a module's origin to its back face.
BACK: dict[str, float] = {"rect": RECT_SIZE / 2, "servo": SERVO_LENGTH / 2}

_X, _Y, _Z = np.eye(3, dtype=int)
# Site -> (point on the face, outward normal), in the frame of the module's last link.
SITE_GEOMETRY: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {
    "rect": {
        "front": (_X * RECT_SIZE / 2, _X),
        "left": (_Y * RECT_SIZE / 2, _Y),
        "right": (-_Y * RECT_SIZE / 2, -_Y),
        "top": (_Z * RECT_SIZE / 2, _Z),
        "bottom": (-_Z * RECT_SIZE / 2, -_Z),
    },
    "servo": {
        "front": (_X * SERVO_LENGTH / 2, _X),
        "top": (_X * SERVO_LENGTH / 4 + _Z * SERVO_WIDTH / 2, _Z),
        "bottom": (_X * SERVO_LENGTH / 4 - _Z * SERVO_WIDTH / 2, -_Z),
    },
}
# The frame a child gets at a site with this normal, before its own rotation:
# x along the normal; +-y by turning about z, +-z by turning about y.
_SITE_FRAMES: dict[tuple[int, ...], np.ndarray] = {
    (1, 0, 0): np.eye(3, dtype=int),
    (0, 1, 0): np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    (0, -1, 0): np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
    (0, 0, 1): np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    (0, 0, -1): np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
}
_QUARTER_TURN_X = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])


def turn_about_x(rotation: int) -> np.ndarray:
    """``rotation`` quarter turns about x, as an integer rotation matrix."""
    return np.linalg.matrix_power(_QUARTER_TURN_X, rotation)


@dataclass(frozen=True)
class Link:
    """One multibody link at rest (servo joints at 0).

    ``parent`` indexes :attr:`Assembly.links` (-1 for the base, links[0]);
    a parent always comes before its children.
    ``position``/``rotation`` place the link frame in the parent link's frame
    (in the world for the base); ``world_position``/``world_rotation`` in the
    world. A ``revolute`` link turns about its own z axis relative to its
    parent; every other link is fixed to its parent.
    """

    shape: str
    parent: int
    position: np.ndarray
    rotation: np.ndarray
    revolute: bool
    world_position: np.ndarray
    world_rotation: np.ndarray

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """World centre and half extents of the link's box."""
        shape = SHAPES[self.shape]
        centre = self.world_position + self.world_rotation @ np.asarray(shape.centre)
        return centre, np.abs(self.world_rotation) @ np.asarray(shape.half_extents)


@dataclass(frozen=True)
class Assembly:
    """The body built from a genome: its links, and the genome part that was kept."""

    links: tuple[Link, ...]  # depth first, as pybullet numbers them
    joints: tuple[int, ...]  # indices of the revolute links, in servo visit order (breadth first)
    body: Design  # the kept part of the genome, a valid design itself
    pruned: int  # genome modules left out

    @property
    def modules(self) -> int:
        return count_modules(self.body)

    def signature(self) -> tuple[Any, ...]:
        """What makes two bodies physically the same, independent of genome details.

        The rigid parts (boxes of links held together by fixed joints, as
        sorted (material, centre, half extents)), the root's rigid part, and
        every joint as (pivot, unsigned axis, the two parts it joins). Leaf
        cubes turned on their axis, modules that assembly leaves out and
        symmetric re-arrangements all give the same signature.
        """
        part_of: list[int] = []
        parts: list[list[tuple[Any, ...]]] = []
        for link in self.links:
            if link.parent < 0 or link.revolute:
                part_of.append(len(parts))
                parts.append([])
            else:
                part_of.append(part_of[link.parent])
            centre, half = link.box
            parts[part_of[-1]].append((SHAPES[link.shape].kind, _rounded(centre), _rounded(half)))
        keys = [tuple(sorted(boxes)) for boxes in parts]
        joints = sorted(
            (
                _rounded(link.world_position),
                _rounded(np.abs(link.world_rotation[:, 2])),
                keys[part_of[link.parent]],
                keys[part_of[i]],
            )
            for i, link in enumerate(self.links)
            if link.revolute
        )
        return keys[0], tuple(sorted(keys)), tuple(joints)


def _rounded(vector: np.ndarray) -> tuple[float, ...]:
    return tuple(round(float(v), 9) + 0.0 for v in vector)  # + 0.0 folds -0.0 into 0.0


def assemble(design: Design) -> Assembly:
    """Place a validated genome's modules breadth first, leaving out overlapping ones."""
    root_rotation = turn_about_x(design["rotation"])
    lowest = min(
        (root_rotation @ np.asarray(shape.centre))[2] - (np.abs(root_rotation) @ np.asarray(shape.half_extents))[2]
        for shape in (SHAPES[name] for name in MODULE_LINKS[design["module"]])
    )
    root_position = np.array([0.0, 0.0, SPAWN_CLEARANCE - lowest])
    links: list[Link] = []
    centres: list[np.ndarray] = []
    halves: list[np.ndarray] = []
    pruned = 0
    body: Design = {}
    # (module, parent link, parent's kept node, site, position and rotation in the parent link frame)
    queue: deque[tuple[dict[str, Any], int, dict[str, Any] | None, str | None, np.ndarray, np.ndarray]] = deque(
        [(design, -1, None, None, root_position, root_rotation)]
    )
    while queue:
        module, parent, kept_parent, site, position, rotation = queue.popleft()
        if parent < 0:
            world_position, world_rotation = position, rotation
        else:
            anchor = links[parent]
            world_position = anchor.world_position + anchor.world_rotation @ position
            world_rotation = anchor.world_rotation @ rotation
        kind = module["module"]
        candidate = [
            Link(shape, parent, position, rotation, False, world_position, world_rotation)
            if i == 0
            else Link(shape, len(links), np.zeros(3), np.eye(3, dtype=int), True, world_position, world_rotation)
            for i, shape in enumerate(MODULE_LINKS[kind])
        ]
        boxes = [link.box for link in candidate]
        if any(_blocked(centre, half, centres, halves) for centre, half in boxes):
            pruned += count_modules(module)
            continue
        links.extend(candidate)
        for centre, half in boxes:
            centres.append(centre)
            halves.append(half)
        node: dict[str, Any] = {"module": kind, "rotation": module["rotation"], "children": {}}
        if kept_parent is None:
            body = node
        else:
            kept_parent["children"][site] = node
        carrier = len(links) - 1  # children hang from the module's last link
        for child_site in SITES[kind]:
            child = module["children"].get(child_site)
            if child is None:
                continue
            point, normal = SITE_GEOMETRY[kind][child_site]
            child_position = point + normal * (GAP + BACK[child["module"]])
            child_rotation = _SITE_FRAMES[tuple(normal)] @ turn_about_x(child["rotation"])
            queue.append((child, carrier, node, child_site, child_position, child_rotation))
    ordered, joints = _depth_first(links)
    return Assembly(ordered, joints, body, pruned)


def _depth_first(links: list[Link]) -> tuple[tuple[Link, ...], tuple[int, ...]]:
    """Links renumbered depth first, and the revolute ones in their breadth-first order.

    pybullet's createMultiBody numbers links by walking the tree depth first
    (children in the order given), whatever order they are passed in; giving
    them in that order makes our indices pybullet's.
    """
    children: list[list[int]] = [[] for _ in links]
    for index, link in enumerate(links[1:], start=1):
        children[link.parent].append(index)
    order: list[int] = []
    stack = [0]
    while stack:
        index = stack.pop()
        order.append(index)
        stack.extend(reversed(children[index]))
    renumber = {old: new for new, old in enumerate(order)}
    ordered = tuple(
        replace(links[old], parent=renumber[links[old].parent] if links[old].parent >= 0 else -1) for old in order
    )
    joints = tuple(renumber[old] for old, link in enumerate(links) if link.revolute)
    return ordered, joints


def _blocked(centre: np.ndarray, half: np.ndarray, centres: list[np.ndarray], halves: list[np.ndarray]) -> bool:
    """Whether a box reaches below the plane or overlaps one of the kept boxes."""
    if centre[2] - half[2] < 0.0:
        return True
    if not centres:
        return False
    gaps = np.abs(np.asarray(centres) - centre) - (np.asarray(halves) + half)
    return bool(np.any(np.all(gaps < -OVERLAP_TOLERANCE, axis=1)))
