"""One rem3d episode: step the multibody under precomputed servo targets.

The loop holds only physics and control: per step one
``setJointMotorControlArray`` call with every servo's target and one
``stepSimulation``. Targets are computed up front with numpy and turned into
Python lists once, so nothing else runs per step.

Progress is the study's fitness (modular_er/eval.py:388, 410-424): the
root's XY distance from the world origin after the last step minus that
after the first step (its ``warm_up`` is 0 s, so ``warm_up_rew`` is the
reward of step 0; the reward is the root's XY distance from the origin,
gym_rem/envs/abstract_three.py:272-281).

A body without servos is stepped with no motor command at all.

Instability is checked after the first step, every CHECK_INTERVAL steps after
it and after the last step, on the root (the multibody's base): pybullet's multibody couples every link
to the base, so a NaN anywhere reaches it within a step. The episode stops
at the first check that fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from coopt.envs.rem3d.assembly import SERVO_FORCE
from coopt.envs.rem3d.world import Robot

CHECK_INTERVAL = 24  # 0.1 s
# Flying off: robots walk a few metres in 20 s and never jump; these bounds
# are an order of magnitude past anything a stable simulation produces.
RUNAWAY_DISTANCE = 100.0  # m from the origin, horizontally
RUNAWAY_HEIGHT = 5.0  # m above the plane (or 1 m below it)
RUNAWAY_SPEED = 20.0  # m/s
RUNAWAY_ANGULAR_SPEED = 200.0  # rad/s


@dataclass(frozen=True)
class Rollout:
    """What happened: the study's progress (NaN if unstable), steps taken, and why it stopped early."""

    progress: float
    steps: int
    unstable: str | None


def instability(robot: Robot) -> str | None:
    """Why the root's state is unusable (NaN, infinite, flying off), or None if it is fine.

    Comparisons are written so that NaN fails them.
    """
    (x, y, z), _ = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    velocity, spin = pb.getBaseVelocity(robot.body, physicsClientId=robot.client)
    if not (math.hypot(x, y) < RUNAWAY_DISTANCE and -1.0 < z < RUNAWAY_HEIGHT):
        return f"root position ({x:.3g}, {y:.3g}, {z:.3g}) m is not finite or flew off"
    speed = math.sqrt(sum(v * v for v in velocity))
    if not speed < RUNAWAY_SPEED:
        return f"root speed {speed:.3g} m/s is not finite or above {RUNAWAY_SPEED:g} m/s"
    angular = math.sqrt(sum(w * w for w in spin))
    if not angular < RUNAWAY_ANGULAR_SPEED:
        return f"root angular speed {angular:.3g} rad/s is not finite or above {RUNAWAY_ANGULAR_SPEED:g} rad/s"
    return None


def run_episode(robot: Robot, targets: np.ndarray) -> Rollout:
    """Simulate ``len(targets)`` (>= 1) steps; ``targets[k, j]`` is ``robot.joints[j]``'s target at step k."""
    client, body, joints = robot.client, robot.body, robot.joints
    rows = targets.tolist()
    forces = [SERVO_FORCE] * len(joints)
    control, step, mode = pb.setJointMotorControlArray, pb.stepSimulation, pb.POSITION_CONTROL
    if not joints:
        control = _no_motors
    length = len(rows)
    control(body, joints, mode, targetPositions=rows[0], forces=forces, physicsClientId=client)
    step(physicsClientId=client)
    reason = instability(robot)
    if reason is not None:
        return Rollout(math.nan, 1, reason)
    first = distance_from_origin(robot)
    for begin in range(1, length, CHECK_INTERVAL):
        for row in rows[begin : begin + CHECK_INTERVAL]:
            control(body, joints, mode, targetPositions=row, forces=forces, physicsClientId=client)
            step(physicsClientId=client)
        reason = instability(robot)
        if reason is not None:
            return Rollout(math.nan, min(begin + CHECK_INTERVAL, length), reason)
    return Rollout(distance_from_origin(robot) - first, length, None)


def distance_from_origin(robot: Robot) -> float:
    """The study's reward, computed as it does (abstract_three.py:275-281: the norm with z set to 0)."""
    (x, y, _), _ = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    return float(np.linalg.norm(np.array([x, y, 0.0])))


def _no_motors(*args: object, **kwargs: object) -> None:
    """Stands in for the motor command of a body without servos."""
