"""The Gymnasium view of a gym-rem 3D design: the problem's pybullet body and episode, one step at a time.

Action: the target angle of every servo of the assembled body (``robot.joints``,
pybullet's order; a servo the assembly pruned has no joint), clipped to the
servo's +-1.57 rad, what the study's sinusoid controller sends: each step is
one ``setJointMotorControlArray`` position command (force and maximum
velocity as the problem's servos) and one 1/240 s ``stepSimulation``.

Observation (float32, ``13 + 2 n_servos``): the root's position (x, y, z),
orientation quaternion (x, y, z, w), linear and angular velocity, then every
servo's angle, then their velocities.

Episode: :func:`.episode.run_episode`'s, step by step: the fitness so far is
the root's horizontal distance from the origin minus that after the first
step (0 after it); the root is checked for instability after the first step,
every ``CHECK_INTERVAL`` steps and after the last (failure fitness -1), as
the episode checks it, so the same targets give the episode's fitness bit
for bit. ``length`` steps (default 4800, 20 s) truncate. A genome without
servos is never simulated by the problem (it scores 0), so it has no env.

Render mode ``rgb_array`` (240 frames per second of simulated time, one per
step): :mod:`.render`, pybullet's TinyRenderer on the env's own client, the
camera following the root.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as pb

from coopt.envs.base import Design
from coopt.envs.gym_view import Advance, DesignEnv
from coopt.envs.rem3d import render
from coopt.envs.rem3d.assembly import SERVO_FORCE, SERVO_LIMIT
from coopt.envs.rem3d.episode import CHECK_INTERVAL, distance_from_origin, instability
from coopt.envs.rem3d.world import DT, BulletWorld, Robot
from coopt.envs.render import RENDER_MODES


class Rem3DEnv(DesignEnv):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1 / DT)}

    def __init__(self, problem, design: Design, length: int, **rendering: Any) -> None:  # problem: Rem3DProblem
        if problem.assemble(design).controller_rows == 0:
            raise ValueError(
                "design: the genome has no servos, so there is nothing to control (the problem scores it 0)"
            )
        self._assembly = problem.assemble(design)
        self._task = problem.params.task
        self._world = BulletWorld()  # its own pybullet client, so envs and the problem's episodes never share one
        self._robot = self._world.build(self._assembly, self._task)
        servos = len(self._robot.joints)
        super().__init__(servos, SERVO_LIMIT, 13 + 2 * servos, length, problem.failure_fitness, **rendering)
        self._first = 0.0
        self._painted: Robot | None = None  # the robot whose links render.paint coloured

    def _start(self) -> np.ndarray:
        self._robot = self._world.build(self._assembly, self._task)
        return self._observe()

    def _advance(self, action: np.ndarray, t: int) -> Advance:
        robot = self._robot
        if robot.joints:
            pb.setJointMotorControlArray(
                robot.body,
                robot.joints,
                pb.POSITION_CONTROL,
                targetPositions=action.tolist(),
                forces=[SERVO_FORCE] * len(robot.joints),
                physicsClientId=robot.client,
            )
        pb.stepSimulation(physicsClientId=robot.client)
        unstable = None
        if t == 0 or t % CHECK_INTERVAL == 0 or t + 1 == self.length:
            unstable = instability(robot)
        distance = distance_from_origin(robot)
        if t == 0:
            self._first = distance
        return Advance(self._observe(), distance - self._first, unstable=unstable)

    def _frame(self, size: tuple[int, int]) -> np.ndarray:
        if self._painted is not self._robot:
            render.paint(self._robot, self._assembly, self._task)
            self._painted = self._robot
        return render.draw(self._robot, size)

    def _observe(self) -> np.ndarray:
        robot = self._robot
        position, orientation = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
        velocity, spin = pb.getBaseVelocity(robot.body, physicsClientId=robot.client)
        states = pb.getJointStates(robot.body, robot.joints, physicsClientId=robot.client) if robot.joints else []
        return np.array(
            [*position, *orientation, *velocity, *spin, *(s[0] for s in states), *(s[1] for s in states)], dtype=float
        )
