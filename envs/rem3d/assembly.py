"""From a rem3d genome to the links of one multibody, as the study's gym-rem 3D builds it.

Pure geometry (numpy, no simulator), so pruning can be tested against hand
computed answers and the design search can compare bodies cheaply. Every
number below is the study's (gym_rem/morph/three/rect.py, servo.py,
gym_rem/morph/module.py, gym_rem/utils/body.py, gym_rem/envs/abstract_three.py,
the URDFs in assets/); coopt's own choices are named as such.

Modules:

- ``rect``: one 0.061 m cube link of 0.1 kg (assets/rect.urdf).
- ``servo``: a ``plate`` link (0.061 x 0.055 x 0.055 m) fixed to the parent
  and a ``body`` link (0.055 x 0.061 x 0.061 m) 0.02 m further along the
  servo's x axis, 0.0825 kg each, joined by a revolute joint about the
  servo's z axis through the body's centre; the body carries the servo's
  children (assets/servo/Servo.urdf; body.py:194-199 swaps the URDF's two
  links so the plate comes first).

Orientation (module.py:418-441): a child at a site with outward direction
``d`` (the site's vector turned by the parent's orientation ``O_p``) gets
``A @ O_p @ T``, ``T`` its own turn by ``rotation`` quarter turns about its
connection axis (rect -z, servo -x) and ``A`` the smallest rotation taking
``O_p @ axis`` onto ``-d`` (Rodrigues; a half turn about a fixed
perpendicular when the two are opposite). The root's orientation is its own
turn ``T``. All turns are quarter turns, so orientations are integer
matrices and every box stays axis-aligned in the world.

Two placements, as in the study:

- Spawn placement, which decides pruning (abstract_three.py:150-199): the
  root's centre is 0.0325 m up; a child's site point is its parent's centre
  plus ``d`` x 0.0305 m (rect.py:96-97, servo.py:199-200, for every site of
  either kind), and the child's centre is that point plus ``d`` x 0.0305 x
  1.01 m for a cube (rect.py:116) or ``d`` x 0.0515 m (half of 0.103) for a
  servo (servo.py:218), the servo's body centred there and its plate 0.02 m
  back. Modules are spawned breadth first; a module is left out with its
  subtree when the box of its first spawned link (the cube, or the servo's
  body: ``getAABB`` of the base link) overlaps a box of a kept module or
  the plane's box, or when any of its boxes overlaps the plane's box (a
  30 x 30 x 0.001 m box centred at z = 0, assets/plane/plane.urdf). Boxes
  that touch overlap (Bullet's AABB test is inclusive).
- Body placement (body.py:185-226): each kept module's first link sits
  2 x 0.0305 = 0.061 m from its parent's last link (cube centre or servo
  body centre) along the site's direction in the parent's frame, turned by
  ``O_p^T @ O_c``; a servo's body sits 0.02 m along the plate's x axis. So
  the body differs from the spawn placement by millimetres, as the study's.

Links are numbered depth first (pybullet's numbering for createMultiBody).
Controller rows (see :func:`~coopt.envs.rem3d.design.genome_servos`) pair with the
joints as in the study: the kept servos' rows in spawn (breadth-first)
order drive the joints in pybullet's (depth-first) order, one to one
(modular_er/eval.py:376 takes the controllers breadth first,
abstract_three.py:213-216, 237 drives joints by pybullet index). Where the
two orders differ a row drives another servo's joint, as in the study.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from coopt.envs.base import Design
from coopt.envs.module_tree import count_modules
from coopt.envs.rem3d.design import SITES, genome_servos

RECT_SIZE = 0.061
RECT_MASS = 0.1
SERVO_WIDTH = 0.061  # servo.py:149 SIZE[1]: site offset and root height
SERVO_LENGTH = 0.103  # servo.py:149 SIZE[0]: spawn centre 0.0515 from the parent's site
PLATE_SIZE = (0.061, 0.055, 0.055)  # Servo.urdf link "Plate"
SERVO_BODY_SIZE = (0.055, 0.061, 0.061)  # Servo.urdf link "Body"
JOINT_OFFSET = 0.02  # Servo.urdf joint origin -0.02: the body 0.02 m past the plate
SERVO_LINK_MASS = 0.0825
SERVO_LIMIT = 1.57  # rad either way (servo.py:186)
SERVO_FORCE = 1.8  # position control force (N m), servo.py:184
SERVO_MAX_VELOCITY = 6.2  # rad/s, servo.py:185
SPAWN_CLEARANCE = 0.002  # rect.py:75, servo.py:169
RECT_FUDGE = 1.01  # rect.py:116: a spawned cube sits 1 % of its size past its site
PLANE_HALF_EXTENTS = (15.0, 15.0, 0.0005)  # plane.urdf box 30 x 30 x 0.001, centred at z = 0
ROOT_HEIGHT = RECT_SIZE / 2 + SPAWN_CLEARANCE  # both kinds: 0.0305 + 0.002


@dataclass(frozen=True)
class Shape:
    """A link's box (centred on the link frame): half extents, mass, and material for comparing bodies."""

    half_extents: tuple[float, float, float]
    mass: float
    kind: str  # "rect" or "servo"


SHAPES: dict[str, Shape] = {
    "rect": Shape((RECT_SIZE / 2,) * 3, RECT_MASS, "rect"),
    "servo_plate": Shape(tuple(v / 2 for v in PLATE_SIZE), SERVO_LINK_MASS, "servo"),  # type: ignore[arg-type]
    "servo_body": Shape(tuple(v / 2 for v in SERVO_BODY_SIZE), SERVO_LINK_MASS, "servo"),  # type: ignore[arg-type]
}
MODULE_LINKS: dict[str, tuple[str, ...]] = {"rect": ("rect",), "servo": ("servo_plate", "servo_body")}

_X, _Y, _Z = np.eye(3, dtype=int)
# Site -> outward direction in the module's frame (rect.py:54-60, servo.py:152-156).
SITE_DIRECTIONS: dict[str, dict[str, np.ndarray]] = {
    "rect": {"front": _X, "left": _Y, "back": -_X, "right": -_Y, "top": _Z},
    "servo": {"top": _Z, "bottom": -_Z, "front": _X},
}
CONNECTION_AXIS: dict[str, np.ndarray] = {"rect": -_Z, "servo": -_X}  # rect.py:70, servo.py:164
# Twice the distance from a spawned module's centre back to its parent's site point (rect.py:116, servo.py:218).
SPAWN_SPAN: dict[str, float] = {"rect": RECT_SIZE, "servo": SERVO_LENGTH}
SPAWN_FUDGE: dict[str, float] = {"rect": RECT_FUDGE, "servo": 1.0}
SITE_SPAN = SERVO_WIDTH  # twice a site point's distance from its module's centre, both kinds (rect.py:97, servo.py:200)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _from_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about unit ``axis``, in the study's float arithmetic (gym_rem/utils/rot.py:105-112)."""
    matrix = np.identity(3) * np.cos(angle)
    matrix += np.sin(angle) * _skew(axis)
    matrix += (1.0 - np.cos(angle)) * np.outer(axis, axis)
    return matrix


def turn(kind: str, rotation: int) -> np.ndarray:
    """``rotation`` quarter turns about the module's connection axis (rect.py:71-72, servo.py:165-166)."""
    return _from_axis(CONNECTION_AXIS[kind].astype(float), rotation * (np.pi / 2.0))


def align(axis: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The study's rotation taking unit ``axis`` onto unit ``target`` (module.py:422-439).

    Float arithmetic as the study's: when the two are opposite, which
    perpendicular the half turn is about depends on |axis x| > |axis z|,
    and in the study's floats that compares rounding residues (6e-17 against
    0) as often as it compares 1 against 0.
    """
    c = axis.dot(target)
    k = _skew(np.cross(axis, target))
    if 1.0 + c != 0.0:
        return np.identity(3) + k + k.dot(k) * (1.0 / (1.0 + c))
    if abs(axis[0]) > abs(axis[2]):
        flip = np.array([-axis[1], axis[0], 0.0])
    else:
        flip = np.array([0.0, -axis[2], axis[1]])
    return _from_axis(flip, np.pi)


@dataclass(frozen=True)
class Link:
    """One multibody link at rest (servo joints at 0).

    ``parent`` indexes :attr:`Assembly.links` (-1 for the base, links[0]);
    a parent always comes before its children.
    ``position``/``rotation`` place the link frame in the parent link's frame
    (in the world for the base); ``world_position``/``world_rotation`` in the
    world. A ``revolute`` link turns about its own z axis relative to its
    parent; every other link is fixed to its parent. Rotations are the
    study's float matrices, quarter turns up to rounding residues (1e-16),
    so that pybullet gets the study's very quaternions.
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
        return self.world_position, np.abs(self.world_rotation) @ np.asarray(SHAPES[self.shape].half_extents)


@dataclass(frozen=True)
class Assembly:
    """The body built from a genome: its links, and the genome part that was kept."""

    links: tuple[Link, ...]  # depth first, as pybullet numbers them
    joints: tuple[int, ...]  # indices of the revolute links, ascending (pybullet's joint order)
    rows: tuple[int, ...]  # the controller row driving each of ``joints`` (see the module docstring)
    body: Design  # the kept part of the genome, a valid design itself
    pruned: int  # genome modules left out
    controller_rows: int  # servos in the genome: the controller's size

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


@dataclass
class _Kept:
    """A kept module during assembly: its orientation, spawn centre, last link and kept genome node."""

    kind: str
    orientation: np.ndarray  # float, the study's
    centre: np.ndarray  # spawn centre
    last_link: int
    node: dict[str, Any]


def spawn_boxes(kind: str, centre: np.ndarray, orientation: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """World (centre, half extents) of a spawned module's boxes, the base link first.

    A cube is its one box; a servo's base link is its body (at the module
    centre) and its plate sits 0.02 m back along the servo's x axis (the
    URDF's joint origin).
    """
    turned = np.abs(np.rint(orientation))
    boxes = [(centre, turned @ np.asarray(SHAPES[MODULE_LINKS[kind][-1]].half_extents))]
    if kind == "servo":
        boxes.append(
            (centre - JOINT_OFFSET * orientation[:, 0], turned @ np.asarray(SHAPES["servo_plate"].half_extents))
        )
    return boxes


def assemble(design: Design) -> Assembly:
    """Spawn a validated genome's modules breadth first, leaving out overlapping ones, and link the rest.

    Positions and orientations are computed with the study's float
    operations in the study's order, so the multibody gets its numbers bit
    for bit (episodes are chaotic: a last-bit difference in a link's
    placement ends a few per cent apart).
    """
    row_of = {id(module): row for row, module in enumerate(genome_servos(design))}
    links: list[Link] = []
    kept_boxes: list[tuple[np.ndarray, np.ndarray]] = []
    kept_rows: list[int] = []  # rows of the kept servos, breadth first
    pruned = 0
    root: _Kept | None = None
    queue: deque[tuple[dict[str, Any], _Kept | None, str | None]] = deque([(design, None, None)])
    while queue:
        module, parent, site = queue.popleft()
        kind = module["module"]
        if parent is None:
            orientation = turn(kind, module["rotation"])
            centre = np.array([0.0, 0.0, ROOT_HEIGHT])
        else:
            # rect.py:96-97 / servo.py:199-200, then module.py:418-441 and rect.py:116 / servo.py:218
            direction = parent.orientation @ SITE_DIRECTIONS[parent.kind][site].astype(float)
            site_point = parent.centre + (direction * SITE_SPAN) / 2.0
            inward = -direction
            orientation = align(parent.orientation @ CONNECTION_AXIS[kind].astype(float), inward) @ parent.orientation
            orientation = orientation @ turn(kind, module["rotation"])
            centre = site_point - (inward * SPAWN_SPAN[kind] * SPAWN_FUDGE[kind]) / 2.0
        boxes = spawn_boxes(kind, centre, orientation)
        # (the root, ROOT_HEIGHT up, clears the plane)
        if parent is not None and (
            any(_overlaps(box, _PLANE) for box in boxes) or any(_overlaps(boxes[0], box) for box in kept_boxes)
        ):
            pruned += count_modules(module)
            continue
        kept_boxes.extend(boxes)
        node: dict[str, Any] = {"module": kind, "rotation": module["rotation"], "children": {}}
        if parent is None:
            position, rotation, anchor = centre, orientation, -1
        else:
            parent.node["children"][site] = node
            # body.py:66-68: twice the site point in the parent's frame, turned by O_p^T O_c
            position = (parent.orientation.T @ (site_point - parent.centre)) * 2.0
            rotation = parent.orientation.T @ orientation
            anchor = parent.last_link
        links.append(_link(MODULE_LINKS[kind][0], anchor, position, rotation, False, links))
        if kind == "servo":  # body.py:48-50: the body at minus the URDF joint origin, unturned
            links.append(
                _link("servo_body", len(links) - 1, np.array([JOINT_OFFSET, 0.0, 0.0]), np.identity(3), True, links)
            )
            kept_rows.append(row_of[id(module)])
        kept = _Kept(kind, orientation, centre, len(links) - 1, node)
        if root is None:
            root = kept
        for child_site in SITES[kind]:
            child = module["children"].get(child_site)
            if child is not None:
                queue.append((child, kept, child_site))
    assert root is not None
    ordered, joints = _depth_first(links)
    return Assembly(ordered, joints, tuple(kept_rows), root.node, pruned, len(row_of))


_PLANE = (np.zeros(3), np.asarray(PLANE_HALF_EXTENTS))


def _link(
    shape: str, parent: int, position: np.ndarray, rotation: np.ndarray, revolute: bool, links: list[Link]
) -> Link:
    """A link placed in its parent's frame, with its world placement worked out."""
    if parent < 0:
        world_position, world_rotation = position, rotation
    else:
        anchor = links[parent]
        world_position = anchor.world_position + anchor.world_rotation @ position
        world_rotation = anchor.world_rotation @ rotation
    return Link(shape, parent, position, rotation, revolute, world_position, world_rotation)


def _overlaps(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether two axis-aligned boxes overlap or touch (Bullet's inclusive AABB test), to 1e-9 m."""
    gaps = np.abs(a[0] - b[0]) - (a[1] + b[1])
    return bool(np.all(np.round(gaps, 9) <= 0.0))


def _depth_first(links: list[Link]) -> tuple[tuple[Link, ...], tuple[int, ...]]:
    """Links renumbered depth first, and the revolute ones in that order.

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
    joints = tuple(sorted(renumber[old] for old, link in enumerate(links) if link.revolute))
    return ordered, joints
