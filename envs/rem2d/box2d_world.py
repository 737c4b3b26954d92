"""The Box2D world of one rem2d episode, built and stepped as the study's gym_rem2D does.

The study runs its robots in pybox2d 2.3.10 (``gym_rem2D/envs/Modular2DEnv.py``
with ``morph/simple_module.py``, ``morph/circular_module.py`` and
``morph/module_utility.py``). This engine uses the same library and builds
the same world, so the same design and controller give the same trajectory:

- a fresh ``b2World()`` per episode: gravity (0, -10), sleeping allowed,
  warm starting and continuous collision on (the library's defaults,
  Modular2DEnv.py:586);
- the terrain first: a hardcore terrain's obstacles, one static body per
  polygon of friction 2.5 in the order the generator made them
  (Modular2DEnv.py:161-167, 236-290), then one static body per segment,
  each with one edge fixture of friction 2.5, category 0x0001
  (Modular2DEnv.py:169-175, 306-317);
- then the modules in visit order, each a dynamic body with one fixture of
  density 1, friction 0.1, restitution 0, category 0x0020 and mask 0x0001
  (so modules touch the ground and never each other): a rectangle
  ``polygonShape(box=(width / 2, height / 2))``, a circle
  ``b2CircleShape(radius)`` (simple_module.py:286-298,
  circular_module.py:191-202);
- each child hangs from its parent by a revolute joint with motor and limit
  enabled, limits -pi/2..pi/2, reference angle 0, max motor torque 50 and
  motor speed 0 (module_utility.py:19-32, the module's ``torque``);
- poses are computed from the parent's body *as Box2D stores it* (float32),
  with upstream's arithmetic (:func:`.geometry.layout` with a ``realise``
  hook), so every body and anchor gets upstream's float32 values;
- a step sets every joint's ``motorSpeed = (target - joint.angle) * gain``
  (``Modular2D.PID``), then ``world.Step(1/50, 180, 60)``
  (Modular2DEnv.py:659-662); fitness reads the root body's x after the step.

Creation order is upstream's because Box2D's contact and solver order follow
it. Box2D is deterministic for the same inputs and call sequence, so the
episode is too.
"""

from __future__ import annotations

from dataclasses import dataclass

import Box2D
import numpy as np
from Box2D.b2 import circleShape, edgeShape, fixtureDef, polygonShape, revoluteJointDef

from coopt.envs.base import Design
from coopt.envs.rem2d.episode import ends_episode
from coopt.envs.rem2d.geometry import Placement, Pose, layout
from coopt.envs.rem2d.terrain import Terrain
from coopt.envs.rem2d.world import DT, JOINT_LIMIT, MAX_MOTOR_TORQUE, MODULE_DENSITY, MODULE_FRICTION, TERRAIN_FRICTION

# Modular2DEnv.py:662: world.Step(1.0/FPS, 6*30, 2*30).
VELOCITY_ITERATIONS = 6 * 30
POSITION_ITERATIONS = 2 * 30
GROUND_CATEGORY = 0x0001
MODULE_CATEGORY = 0x0020
MODULE_MASK = 0x0001


@dataclass
class Box2DWorld:
    """A ready-to-step Box2D world and the handles an episode drives.

    ``bodies`` are the built modules in visit order (root first); joint ``j``
    connects ``bodies[parents[j]]`` to ``bodies[j + 1]`` and belongs to the
    design's module ``joint_modules[j]`` (its visit index, counting modules
    that were not built).
    """

    world: Box2D.b2World
    bodies: list[Box2D.b2Body]
    joints: list[Box2D.b2RevoluteJoint]
    parents: list[int]
    joint_modules: list[int]

    def drive(self, targets: np.ndarray, gain: float) -> list[float]:
        """Per row of ``targets``: set every motor's speed, step once; the root's x after each step.

        Stops after the first step whose x is below 0 or beyond EXIT_X (the episode's early ends).
        """
        step, root, joints = self.world.Step, self.bodies[0], self.joints
        xs = []
        for row in targets.tolist():
            for joint, target in zip(joints, row):
                joint.motorSpeed = (target - joint.angle) * gain
            step(DT, VELOCITY_ITERATIONS, POSITION_ITERATIONS)
            x = root.position[0]
            xs.append(x)
            if ends_episode(x):
                break
        return xs

    def body_states(self) -> np.ndarray:
        """``(n_bodies, 5)``: x, y, vx, vy, angular velocity of every body."""
        return np.array(
            [(*body.position, *body.linearVelocity, body.angularVelocity) for body in self.bodies], dtype=float
        )

    def observation(self) -> np.ndarray:
        """The root's x, y, angle, vx, vy, angular velocity, then every joint's angle, then their speeds."""
        root = self.bodies[0]
        return np.array(
            [
                *root.position,
                root.angle,
                *root.linearVelocity,
                root.angularVelocity,
                *(joint.angle for joint in self.joints),
                *(joint.speed for joint in self.joints),
            ],
            dtype=float,
        )

    def extend_ground(self, states: np.ndarray, steps: int) -> None:
        """Nothing to do: the whole terrain is in the world (static bodies cost Box2D nothing per step)."""


def build_box2d_world(design: Design, terrain: Terrain, max_motor_torque: float = MAX_MOTOR_TORQUE) -> Box2DWorld:
    """The (validated) design's built modules at their spawn poses, on the whole terrain, motors at rest."""
    world = Box2D.b2World()
    for polygon in terrain.obstacles:
        world.CreateStaticBody(
            fixtures=fixtureDef(shape=polygonShape(vertices=list(polygon)), friction=TERRAIN_FRICTION)
        )
    points = terrain.points
    for a, b in zip(points, points[1:]):
        edge = fixtureDef(shape=edgeShape(vertices=[a, b]), friction=TERRAIN_FRICTION, categoryBits=GROUND_CATEGORY)
        world.CreateStaticBody(fixtures=edge)

    body_of: dict[int, Box2D.b2Body] = {}

    def realise(index: int, placement: Placement) -> Pose:
        body = world.CreateDynamicBody(
            position=placement.position, angle=placement.angle, fixtures=_module_fixture(placement)
        )
        body_of[index] = body
        return (body.position[0], body.position[1]), body.angle

    placements = layout(design, realise)
    bodies = list(body_of.values())
    index_of = {index: i for i, index in enumerate(body_of)}
    joints, parents, joint_modules = [], [], []
    for index, placement in enumerate(placements):
        if placement.parent < 0 or not placement.expressed:
            continue
        joints.append(
            world.CreateJoint(
                revoluteJointDef(
                    bodyA=body_of[placement.parent],
                    bodyB=body_of[index],
                    localAnchorA=placement.anchor_parent,
                    localAnchorB=placement.anchor_child,
                    enableMotor=True,
                    enableLimit=True,
                    maxMotorTorque=max_motor_torque,
                    motorSpeed=0.0,
                    lowerAngle=-JOINT_LIMIT,
                    upperAngle=JOINT_LIMIT,
                )
            )
        )
        parents.append(index_of[placement.parent])
        joint_modules.append(index)
    return Box2DWorld(world, bodies, joints, parents, joint_modules)


def _module_fixture(placement: Placement) -> fixtureDef:
    if placement.shape == "circle":
        shape = circleShape(radius=placement.radius)
    else:
        shape = polygonShape(box=(placement.width / 2, placement.height / 2))
    return fixtureDef(
        shape=shape,
        density=MODULE_DENSITY,
        friction=MODULE_FRICTION,
        restitution=0.0,
        categoryBits=MODULE_CATEGORY,
        maskBits=MODULE_MASK,
    )
