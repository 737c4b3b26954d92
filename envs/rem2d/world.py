"""The pymunk world of one episode: terrain plus the assembled robot, no controller.

Physics constants follow upstream gym_rem2D (Box2D) where pymunk allows:
gravity -10 (``b2World()``'s default), modules of density 1 and friction 0.1
that collide with the ground only, terrain friction 2.5, no restitution, no
damping. Joints are a PivotJoint at the site, a RotaryLimitJoint of +-pi/2
around the spawn pose and a SimpleMotor whose torque is capped at 50. As in
upstream's pybox2d joints (see :mod:`.geometry`), a joint's angle is the
child's angle minus the parent's minus that difference at spawn (``rest``).

Two timing differences from Box2D remain: Chipmunk moves bodies with the
velocities of the previous step before solving (Box2D solves, then moves), so
positions lag Box2D's by one step; and its joint limit and contacts are soft
(bias) where Box2D's are corrected by position iterations.

Two pymunk/Box2D differences are compensated:

- friction: Box2D mixes two shapes' coefficients as sqrt(a * b), pymunk as
  a * b. Each shape gets the square root of its upstream coefficient, so a
  module on the ground has upstream's 0.5 (sqrt(0.1 * 2.5)), not 0.25;
- collision slop: pymunk's default (0.1) assumes pixel units; here it is
  Box2D's linear slop, 0.005 m.

A fresh Space is built for every episode. pymunk numbers shapes per space and
orders contacts by those numbers, so reusing a space across episodes would
make an episode's result depend on the episodes run before it. Building all
199 terrain segments would cost about a third of an 8-module episode, so the
ground is added in chunks, only where the robot can reach it (:class:`Ground`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk
import pymunk.batch
from pymunk._chipmunk_cffi import ffi as _chipmunk_ffi
from pymunk._chipmunk_cffi import lib as _chipmunk

from coopt.envs.base import Design
from coopt.envs.rem2d.episode import EXIT_X
from coopt.envs.rem2d.geometry import Placement, layout
from coopt.envs.rem2d.native import load
from coopt.envs.rem2d.terrain import TERRAIN_STEP, Terrain

DT = 1 / 50
GRAVITY = (0.0, -10.0)
MODULE_DENSITY = 1.0
MODULE_FRICTION = 0.1
TERRAIN_FRICTION = 2.5
COLLISION_SLOP = 0.005
JOINT_LIMIT = math.pi / 2
MAX_MOTOR_TORQUE = 50.0

# Category bits: the ground collides with everything, modules only with the ground.
GROUND_FILTER = pymunk.ShapeFilter(categories=0b01)
MODULE_FILTER = pymunk.ShapeFilter(categories=0b10, mask=0b01)

# Terrain segments per chunk, and the ground kept beyond the modules' extent.
CHUNK_SEGMENTS = 4
GROUND_MARGIN = 2.0

_ffi, _drive = load()
# The Chipmunk functions drive.c calls, from pymunk's own compiled module.
_CHIPMUNK_FUNCTIONS = {
    member: _chipmunk_ffi.cast("void *", _chipmunk_ffi.addressof(_chipmunk, name))
    for member, name in (
        ("space_step", "cpSpaceStep"),
        ("body_get_angle", "cpBodyGetAngle"),
        ("simple_motor_set_rate", "cpSimpleMotorSetRate"),
        ("body_get_position", "cpBodyGetPosition"),
    )
}

_STATE_FIELDS = (
    pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)


class Ground:
    """The terrain's segments (and a hardcore terrain's obstacles), added to the space chunk by chunk.

    :meth:`cover` guarantees ground under an x interval; chunks once added stay.
    Physically this is the full terrain as long as no module gets past the
    covered interval between two calls, which the episode ensures by covering
    a margin that grows with the robot's speed. Which chunks get added depends
    only on the trajectory, so episodes stay deterministic.
    """

    def __init__(self, space: pymunk.Space, terrain: Terrain) -> None:
        self._space = space
        self._points = terrain.points
        self._n_chunks = math.ceil((len(self._points) - 1) / CHUNK_SEGMENTS)
        self._chunk_width = CHUNK_SEGMENTS * TERRAIN_STEP
        # a hardcore terrain's obstacles: those each chunk overlaps, and those already in the space
        self._obstacles = terrain.obstacles
        self._overlapping: dict[int, list[int]] = {}
        for i, polygon in enumerate(terrain.obstacles):
            xs = [x for x, _ in polygon]
            for chunk in range(self._chunk_of(min(xs)), self._chunk_of(max(xs)) + 1):
                self._overlapping.setdefault(chunk, []).append(i)
        self._obstacles_added: set[int] = set()
        self.first_chunk = self.end_chunk = 0  # chunks [first_chunk, end_chunk) are in the space

    def _chunk_of(self, x: float) -> int:
        """The chunk whose x interval holds ``x``, clamped to the terrain's."""
        return min(max(int(x // self._chunk_width), 0), self._n_chunks - 1)

    def cover(self, x_low: float, x_high: float) -> None:
        """Make sure every terrain segment overlapping ``[x_low, x_high]`` is in the space."""
        first, end = self._chunk_of(x_low), self._chunk_of(x_high) + 1
        if self.first_chunk == self.end_chunk:
            self._add(first, end)
            self.first_chunk, self.end_chunk = first, end
            return
        if first < self.first_chunk:
            self._add(first, self.first_chunk)
            self.first_chunk = first
        if end > self.end_chunk:
            self._add(self.end_chunk, end)
            self.end_chunk = end

    def _add(self, first_chunk: int, end_chunk: int) -> None:
        points = self._points
        last = len(points) - 1
        friction = math.sqrt(TERRAIN_FRICTION)
        segments = []
        for i in range(first_chunk * CHUNK_SEGMENTS, min(end_chunk * CHUNK_SEGMENTS, last)):
            segment = pymunk.Segment(self._space.static_body, points[i], points[i + 1], 0.0)
            # Neighbours let contacts slide smoothly across the polyline's vertices.
            segment.set_neighbors(points[max(i - 1, 0)], points[min(i + 2, last)])
            segment.friction = friction
            segment.filter = GROUND_FILTER
            segments.append(segment)
        for chunk in range(first_chunk, end_chunk):
            for i in self._overlapping.get(chunk, ()):
                if i not in self._obstacles_added:
                    self._obstacles_added.add(i)
                    shape = pymunk.Poly(self._space.static_body, self._obstacles[i])
                    shape.friction = friction
                    shape.filter = GROUND_FILTER
                    segments.append(shape)
        self._space.add(*segments)


@dataclass
class World:
    """A ready-to-step space and the handles an episode drives.

    ``bodies`` are the built modules in visit order (root first); joint ``j``
    connects ``bodies[parents[j]]`` to ``bodies[j + 1]``, is driven by
    ``motors[j]``, has reference angle ``rests[j]`` and belongs to the
    design's module ``joint_modules[j]`` (its visit index, counting modules
    that were not built).
    A pymunk motor's ``rate`` is parent minus child angular velocity, the
    opposite sign of Box2D's ``motorSpeed``.
    """

    space: pymunk.Space
    ground: Ground
    bodies: list[pymunk.Body]
    motors: list[pymunk.SimpleMotor]
    parents: list[int]
    rests: list[float]
    joint_modules: list[int]
    _states: pymunk.batch.Buffer
    _robot: object = field(init=False, repr=False)  # drive.c's Rem2DRobot
    _robot_arrays: tuple = field(init=False, repr=False)  # the memory its pointers point to

    def __post_init__(self) -> None:
        self._robot_arrays = (
            _ffi.new("void *[]", [_chipmunk_ffi.cast("void *", body._body) for body in self.bodies]),
            _ffi.new("void *[]", [_chipmunk_ffi.cast("void *", motor._constraint) for motor in self.motors]),
            _ffi.new("int[]", self.parents),
            _ffi.new("double[]", self.rests),
        )
        bodies, motors, parents, rests = self._robot_arrays
        self._robot = _ffi.new(
            "Rem2DRobot *",
            {
                **_CHIPMUNK_FUNCTIONS,
                "space": _chipmunk_ffi.cast("void *", self.space._space),
                "bodies": bodies,
                "n_bodies": len(self.bodies),
                "motors": motors,
                "parents": parents,
                "rests": rests,
                "n_joints": len(self.motors),
                "dt": DT,
                "x_low": 0.0,
                "x_high": EXIT_X,
            },
        )

    def drive(self, targets: np.ndarray, gain: float) -> list[float]:
        """Per row of ``targets`` (steps x joints): set every motor, step once; the root's x after each step.

        Each motor gets ``rate = gain * (joint angle - target)``, pymunk's sign
        for upstream's ``motorSpeed = 1.9 * (target - angle)``. Stops after the
        first step whose x is below 0 or beyond EXIT_X (the episode's early
        ends). The loop is compiled (``drive.c``, :mod:`.native`): at 30 solver
        iterations an 8-module step takes only about 7.5 us on a quiet
        machine, and the same loop in Python, even calling Chipmunk's
        functions directly (15 calls a step), added about 4 us. Like that
        loop it calls the Chipmunk functions pymunk wraps, not ``Space.step``,
        whose own bookkeeping (deferred adds and removes, post-step
        callbacks) an episode does not use.
        """
        targets = np.ascontiguousarray(targets, dtype=float)
        if targets.ndim != 2 or targets.shape[1] != len(self.motors):
            raise ValueError(f"targets must have shape (steps, {len(self.motors)}), got {targets.shape}")
        xs = _ffi.new("double[]", len(targets))
        taken = _drive.rem2d_drive(self._robot, _ffi.from_buffer("double[]", targets), len(targets), gain, xs)
        return _ffi.unpack(xs, taken)

    def extend_ground(self, states: np.ndarray, steps: int) -> None:
        """Add the ground the bodies (``states`` as :meth:`body_states`) can reach in twice ``steps`` steps."""
        reach = GROUND_MARGIN + 2 * steps * DT * float(np.abs(states[:, 2]).max())
        self.ground.cover(float(states[:, 0].min()) - reach, float(states[:, 0].max()) + reach)

    def observation(self) -> np.ndarray:
        """As :meth:`.box2d_world.Box2DWorld.observation`: root x, y, angle, velocities, joint angles, joint speeds."""
        root = self.bodies[0]
        pairs = [(self.bodies[parent], self.bodies[j + 1]) for j, parent in enumerate(self.parents)]
        return np.array(
            [
                *root.position,
                root.angle,
                *root.velocity,
                root.angular_velocity,
                *(child.angle - parent.angle - rest for (parent, child), rest in zip(pairs, self.rests)),
                *(child.angular_velocity - parent.angular_velocity for parent, child in pairs),
            ],
            dtype=float,
        )

    def body_states(self) -> np.ndarray:
        """``(n_bodies, 5)``: x, y, vx, vy, angular velocity of every body, in one call.

        Chipmunk lists dynamic bodies first, in the order they were added,
        then the static ground body, which is dropped.
        """
        self._states.clear()
        pymunk.batch.get_space_bodies(self.space, _STATE_FIELDS, self._states)
        return np.frombuffer(self._states.float_buf()).reshape(-1, 5)[: len(self.bodies)].copy()


def build_world(
    design: Design,
    terrain: Terrain,
    solver_iterations: int,
    max_motor_torque: float = MAX_MOTOR_TORQUE,
) -> World:
    """The (validated) design's built modules at their spawn poses, motors at rest."""
    space = pymunk.Space()
    space.gravity = GRAVITY
    space.iterations = solver_iterations
    space.collision_slop = COLLISION_SLOP

    placements = layout(design)
    body_of: dict[int, int] = {}  # visit index -> index in bodies
    bodies: list[pymunk.Body] = []
    motors: list[pymunk.SimpleMotor] = []
    parents: list[int] = []
    rests: list[float] = []
    joint_modules: list[int] = []
    for index, placement in enumerate(placements):
        if not placement.expressed:
            continue
        body_of[index] = len(bodies)
        child = _module_body(space, placement)
        bodies.append(child)
        if placement.parent < 0:
            continue
        parent = bodies[body_of[placement.parent]]
        motor = pymunk.SimpleMotor(parent, child, 0.0)
        motor.max_force = max_motor_torque
        space.add(
            pymunk.PivotJoint(parent, child, placement.anchor_parent, placement.anchor_child),
            pymunk.RotaryLimitJoint(
                parent, child, placement.rest_angle - JOINT_LIMIT, placement.rest_angle + JOINT_LIMIT
            ),
            motor,
        )
        motors.append(motor)
        parents.append(body_of[placement.parent])
        rests.append(placement.rest_angle)
        joint_modules.append(index)

    ground = Ground(space, terrain)
    extents = [(p.position[0], p.half_extents()[0]) for p in placements if p.expressed]
    ground.cover(
        min(x - half for x, half in extents) - GROUND_MARGIN,
        max(x + half for x, half in extents) + GROUND_MARGIN,
    )
    return World(space, ground, bodies, motors, parents, rests, joint_modules, pymunk.batch.Buffer())


def _module_body(space: pymunk.Space, placement: Placement) -> pymunk.Body:
    body = pymunk.Body()
    body.position = placement.position
    body.angle = placement.angle
    if placement.shape == "circle":
        shape: pymunk.Shape = pymunk.Circle(body, placement.radius)
    else:
        shape = pymunk.Poly.create_box(body, (placement.width, placement.height))
    shape.density = MODULE_DENSITY
    shape.friction = math.sqrt(MODULE_FRICTION)
    shape.filter = MODULE_FILTER
    space.add(body, shape)
    return body
