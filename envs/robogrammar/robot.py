"""From a complete robot graph to a kinematic tree of capsule links, placed on the floor.

This is RoboGrammar's ``buildRobot`` plus the study's preparation of a robot
for simulation (``build_normalized_robot`` and ``presimulate``):

- the tree is built breadth first from the root; a node reached by several
  edges is instantiated once per edge, which is how one limb becomes a
  mirrored pair (an edge with ``mirror`` mirrors its whole subtree across the
  xy plane: the joint rotation's x and y and the hinge axis's z change sign);
- a link is a capsule along its local x axis, its frame at its centre;
  a joint sits at ``offset`` along the parent (0 start, 1 end) and the child
  starts there; the child's rest orientation relative to the parent is the
  inverse of the edge's rotation (Bullet's ``rotParentToThis``);
- mass is length x density; all body segments (radius 0.045) together weigh
  as much as one segment;
- the robot is turned 180 degrees about y (the world is y-up), so the body
  trails behind its base towards -x and forward is +x, and it is placed with
  its front at x = 0 and its lowest point on the floor (y = 0), using
  Bullet's box-shaped AABB of each capsule;
- a robot whose links overlap in that pose self-collides and is rejected.
  Links collide unless they are rigidly attached (through fixed joints) or one
  is the other's direct parent, as in RoboGrammar's Bullet world.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from coopt.envs.robogrammar.geometry import Quaternion, Vector, quat_conj, quat_matrix, quat_mul, segment_distance
from coopt.envs.robogrammar.graph import GrammarError, Graph

BODY_RADIUS = 0.045  # how the study tells body segments from limb links
BASE_ROTATION: Quaternion = (0.0, 0.0, 1.0, 0.0)  # 180 degrees about y


@dataclass(frozen=True)
class Link:
    name: str  # "<index>:<graph node name>", unique within the robot
    parent: int  # -1 for the base
    joint_type: str  # "free" for the base, else "hinge" or "fixed"
    joint_offset: float
    joint_rotation: Quaternion  # mirroring applied
    joint_axis: Vector  # mirroring applied
    length: float
    radius: float
    mass: float
    friction: float

    @property
    def inertia(self) -> tuple[float, float, float]:
        """Principal moments as Bullet computes them for a capsule: those of its bounding box."""
        lx, lw = self.length + 2 * self.radius, 2 * self.radius
        scaled = self.mass / 12.0
        return (scaled * (2 * lw * lw), scaled * (lx * lx + lw * lw), scaled * (lx * lx + lw * lw))


@dataclass(frozen=True)
class Robot:
    links: tuple[Link, ...]
    positions: np.ndarray  # (n, 3) link centres in the world, in the placed rest pose
    rotations: tuple[Quaternion, ...]  # link orientations in the world

    @property
    def dof(self) -> int:
        return sum(link.joint_type == "hinge" for link in self.links)

    def endpoints(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Ends of link i's capsule axis in the world."""
        half = quat_matrix(self.rotations[i])[:, 0] * (self.links[i].length / 2)
        return self.positions[i] - half, self.positions[i] + half

    def rigid_root(self, i: int) -> int:
        """The link i is rigidly attached to through fixed joints (itself if its joint moves)."""
        while self.links[i].joint_type == "fixed":
            i = self.links[i].parent
        return i

    def self_collisions(self) -> list[tuple[int, int, float]]:
        """Pairs of links that may collide and overlap in the rest pose, with the overlap depth.

        A pair whose centres are farther apart than their half lengths and radii
        together, by a margin far above rounding, cannot overlap and is not
        measured (the triangle inequality bounds the axes' distance from below).
        """
        found = []
        n = len(self.links)
        roots = [self.rigid_root(i) for i in range(n)]
        ends = [self.endpoints(i) for i in range(n)]
        reach = np.array([link.length / 2 + link.radius for link in self.links])
        apart = np.linalg.norm(self.positions[:, None, :] - self.positions[None, :, :], axis=-1)
        near = apart - reach[:, None] - reach[None, :] <= 1e-6
        for i in range(n):
            for j in range(i + 1, n):
                if not near[i, j] or roots[i] == roots[j] or self.links[j].parent == i or self.links[i].parent == j:
                    continue
                gap = segment_distance(*ends[i], *ends[j])
                depth = self.links[i].radius + self.links[j].radius - gap
                if depth > 1e-9:
                    found.append((i, j, depth))
        return found


def build_robot(graph: Graph) -> Robot:
    """The placed robot for a complete graph (raises GrammarError for nonterminals left)."""
    if graph.nonterminals():
        raise GrammarError(f"graph is not a complete robot: nonterminals {', '.join(graph.nonterminals())} remain")
    links = _normalise_body_mass(_tree(graph))
    rotations, positions = _rest_pose(links, BASE_ROTATION, np.zeros(3))
    lower, upper = _bullet_aabb(links, rotations, positions)
    positions = positions + np.array([-upper[0], -lower[1], 0.0])
    return Robot(tuple(links), positions, tuple(rotations))


def _root(graph: Graph) -> int:
    """Follow edges backwards from node 0 (bounded, in case of a cycle), as RoboGrammar does."""
    root = 0
    for _ in range(len(graph.edges)):
        parent = next((e.tail for e in graph.edges if e.head == root), None)
        if parent is None:
            break
        root = parent
    return root


def _tree(graph: Graph) -> list[Link]:
    links: list[Link] = []
    # (node, parent link, edge attributes or None for the base, mirrored)
    queue = deque([(_root(graph), -1, None, False)])
    while queue:
        node_index, parent, edge, mirror = queue.popleft()
        node = graph.nodes[node_index].attrs
        if edge is None:
            joint = ("free", 1.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        else:
            w, x, y, z = edge.rotation
            ax, ay, az = edge.axis
            rotation, axis = ((w, -x, -y, z), (ax, ay, -az)) if mirror else (edge.rotation, edge.axis)
            joint = (edge.joint_type, edge.offset, rotation, axis)
        index = len(links)
        links.append(
            Link(
                name=f"{index}:{graph.nodes[node_index].name}",
                parent=parent,
                joint_type=joint[0],
                joint_offset=joint[1],
                joint_rotation=joint[2],
                joint_axis=joint[3],
                length=node.length,
                radius=node.radius,
                mass=node.length * node.density,
                friction=node.friction,
            )
        )
        if len(links) > 1000:
            raise GrammarError("graph unfolds into more than 1000 links (a cycle?)")
        for e in graph.edges:
            if e.tail == node_index:
                queue.append((e.head, index, e.attrs, mirror != e.attrs.mirror))
    return links


def _normalise_body_mass(links: list[Link]) -> list[Link]:
    """All body segments together weigh what one does (the last one found, as in the study)."""
    # np.isclose's test (rtol 1e-5, atol 1e-8), on Python floats
    body = [i for i, link in enumerate(links) if abs(link.radius - BODY_RADIUS) <= 1e-8 + 1e-5 * BODY_RADIUS]
    if not body:
        return links
    target = links[body[-1]].mass
    total_length = sum(links[i].length for i in body)
    out = list(links)
    for i in body:
        out[i] = replace(links[i], mass=links[i].length * target / total_length)
    return out


def _rest_pose(links: list[Link], base_rotation: Quaternion, base_position: np.ndarray):
    rotations: list[Quaternion] = []
    positions = np.zeros((len(links), 3))
    for i, link in enumerate(links):
        if link.parent < 0:
            rotations.append(base_rotation)
            positions[i] = base_position
            continue
        parent = links[link.parent]
        rotation = quat_mul(rotations[link.parent], quat_conj(link.joint_rotation))
        pivot = positions[link.parent] + quat_matrix(rotations[link.parent]) @ np.array(
            [(link.joint_offset - 0.5) * parent.length, 0.0, 0.0]
        )
        positions[i] = pivot + quat_matrix(rotation) @ np.array([link.length / 2, 0.0, 0.0])
        rotations.append(rotation)
    return rotations, positions


def _bullet_aabb(links: list[Link], rotations: list[Quaternion], positions: np.ndarray):
    lower, upper = np.full(3, np.inf), np.full(3, -np.inf)
    for link, rotation, position in zip(links, rotations, positions):
        half = np.array([link.radius + link.length / 2, link.radius, link.radius])
        extent = np.abs(quat_matrix(rotation)) @ half
        lower, upper = np.minimum(lower, position - extent), np.maximum(upper, position + extent)
    return lower, upper


def describe_collisions(robot: Robot, collisions: list[tuple[int, int, float]]) -> str:
    pairs = ", ".join(
        f"links {robot.links[i].name} and {robot.links[j].name} overlap by {depth * 1000:.1f} mm"
        for i, j, depth in collisions
    )
    return f"design self-collides in its rest pose: {pairs}"
