"""The pybullet side of rem3d: one DIRECT client, reset and rebuilt per episode.

Connecting costs far more than resetting, so a :class:`BulletWorld` keeps one
client for its lifetime (one per problem instance, hence one per worker
process) and every episode starts with ``resetSimulation``: the same
commands on a reset client give bit-identical episodes.

World, as the study's gym_rem/envs/abstract_three.py:101-118: z up, gravity
-9.81, dt 1/240 s, ``contactERP`` 0, and its plane (assets/plane/plane.urdf):
a static 30 x 30 x 0.001 m box centred at z = 0 in maximal coordinates,
lateral friction 0.9 (line 113) and a friction anchor (the URDF's
``<friction_anchor/>``). Self-collision is on (``URDF_USE_SELF_COLLISION``:
links collide unless one is the other's parent). Link friction is the
study's as it ends up: its builder copies each module URDF's lateral
friction 0.9 with ``changeDynamics(uid, lid)`` for lid = 0..n-1
(gym_rem/utils/body.py:151-165), one index off, so every link gets 0.9 and
the base keeps pybullet's default 0.5. Each link's collision shape is a
one-box compound (``createCollisionShapeArray``, body.py:171-180); inertia
comes from the box and mass. The multibody has no hard joint limits
(neither has the study's); the controller keeps its targets within
+-SERVO_LIMIT.

On an arena (:mod:`.arena`) the heightfield is loaded after the robot is
built and the plane removed, as gym-rem's ``reset`` does (abstract_three.py:236-243).

Servo motors: position control with force SERVO_FORCE and maximum velocity
SERVO_MAX_VELOCITY. ``setJointMotorControlArray`` has no maximum velocity
argument, but pybullet keeps a motor's velocity clamp until it is set again,
so :meth:`BulletWorld.build` sets it once per joint with
``setJointMotorControl2`` and episodes then send all targets in one call per
step.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from coopt.envs.rem3d.arena import ARENAS, STUDY_TASK, load_arena
from coopt.envs.rem3d.assembly import PLANE_HALF_EXTENTS, SERVO_FORCE, SERVO_MAX_VELOCITY, SHAPES, Assembly

DT = 1.0 / 240.0
GRAVITY = -9.81
PLANE_FRICTION = 0.9
LINK_FRICTION = 0.9  # assets/rect.urdf, assets/servo/Servo.urdf <lateral_friction>
CONTACT_ERP = 0.0


@dataclass(frozen=True)
class Robot:
    """A built multibody: its client, body id and servo joint indices (ascending, pybullet's order)."""

    client: int
    body: int
    joints: list[int]


class BulletWorld:
    """A pybullet DIRECT client that builds one robot at a time."""

    def __init__(self) -> None:
        self.client = pb.connect(pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not start a DIRECT physics client")
        weakref.finalize(self, _disconnect, self.client)

    def build(self, assembly: Assembly, task: str = STUDY_TASK) -> Robot:
        """Reset the world: plane, gravity, time step and ``assembly`` as one multibody; on an
        arena ``task``, its heightfield in place of the plane."""
        cid = self.client
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, GRAVITY, physicsClientId=cid)
        pb.setTimeStep(DT, physicsClientId=cid)
        pb.setPhysicsEngineParameter(contactERP=CONTACT_ERP, physicsClientId=cid)
        plane = pb.createMultiBody(
            0.0,
            pb.createCollisionShape(pb.GEOM_BOX, halfExtents=PLANE_HALF_EXTENTS, physicsClientId=cid),
            useMaximalCoordinates=True,
            physicsClientId=cid,
        )
        pb.changeDynamics(plane, -1, lateralFriction=PLANE_FRICTION, frictionAnchor=1, physicsClientId=cid)
        shapes = {
            name: pb.createCollisionShapeArray(
                shapeTypes=[pb.GEOM_BOX], halfExtents=[shape.half_extents], physicsClientId=cid
            )
            for name, shape in SHAPES.items()
        }
        base, links = assembly.links[0], assembly.links[1:]
        body = pb.createMultiBody(
            baseMass=SHAPES[base.shape].mass,
            baseCollisionShapeIndex=shapes[base.shape],
            baseVisualShapeIndex=-1,
            basePosition=base.position.tolist(),
            baseOrientation=quaternion(base.rotation),
            baseInertialFramePosition=(0.0, 0.0, 0.0),
            linkMasses=[SHAPES[link.shape].mass for link in links],
            linkCollisionShapeIndices=[shapes[link.shape] for link in links],
            linkVisualShapeIndices=[-1] * len(links),
            linkPositions=[link.position.tolist() for link in links],
            linkOrientations=[quaternion(link.rotation) for link in links],
            linkInertialFramePositions=[(0.0, 0.0, 0.0)] * len(links),
            linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * len(links),
            # pybullet numbers the base 0 here and link k as k + 1: our link indices.
            linkParentIndices=[link.parent for link in links],
            linkJointTypes=[pb.JOINT_REVOLUTE if link.revolute else pb.JOINT_FIXED for link in links],
            linkJointAxis=[(0.0, 0.0, 1.0)] * len(links),
            flags=pb.URDF_USE_SELF_COLLISION,
            physicsClientId=cid,
        )
        if body < 0:
            raise RuntimeError(f"pybullet could not create the multibody ({len(assembly.links)} links)")
        for link in range(len(links)):
            pb.changeDynamics(body, link, lateralFriction=LINK_FRICTION, physicsClientId=cid)
        # Joint j of the multibody is the joint of our link j + 1.
        joints = [index - 1 for index in assembly.joints]
        for joint in joints:
            pb.setJointMotorControl2(
                body,
                joint,
                pb.POSITION_CONTROL,
                targetPosition=0.0,
                force=SERVO_FORCE,
                maxVelocity=SERVO_MAX_VELOCITY,
                physicsClientId=cid,
            )
        if task in ARENAS:
            load_arena(cid, task)
            pb.removeBody(plane, physicsClientId=cid)
        return Robot(cid, body, joints)


def quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """A proper rotation matrix as pybullet's quaternion (x, y, z, w)."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    return tuple(float(v) for v in q)  # type: ignore[return-value]


def _disconnect(client: int) -> None:
    if pb.isConnected(physicsClientId=client):
        pb.disconnect(physicsClientId=client)
