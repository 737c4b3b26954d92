"""The Gymnasium view of a gym-rem 2D design: the problem's world and episode rules, one step at a time.

Action: the target angle of every built joint (``n_joints``, in visit order
of the joints' child modules), what the study's sinusoid controller feeds the
motors: each step every motor turns at ``motor_gain x (target - angle)``
(upstream's ``Modular2D.PID``) for one 1/50 s physics step. Targets are
clipped to +-(pi + 1), every value the sinusoids produce (amplitude <= 1,
|offset| <= pi); beyond +-pi/2 a target presses the joint against its limit.

Observation (float32, ``6 + 2 n_joints``): the root module's x, y, angle,
x and y velocity and angular velocity, then every joint's angle (child minus
parent minus rest), then every joint's speed.

Episode: :func:`.episode.run_episode`'s, step by step: the fitness so far is
the root's last positive x (it spawns at x = 5, so the first reward is about
5); a root below x = 0 ends the episode (fitness: its last positive x), past
x = 100 ends it with the bonus for the steps left; every ``CHECK_INTERVAL``
steps and at an early end the bodies are checked for instability (failure
fitness -100) and the pymunk world extends its ground, exactly as the
episode does, so the same targets give the episode's fitness bit for bit.
``length`` steps (default 424) truncate.

Render mode ``rgb_array`` (50 frames per second of simulated time, one per
step): :mod:`.render`, the engine's bodies and the terrain, the camera on the root.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from coopt.envs.base import Design
from coopt.envs.gym_view import Advance, DesignEnv
from coopt.envs.rem2d import render
from coopt.envs.rem2d.episode import CHECK_INTERVAL, EXIT_X, ends_episode, instability
from coopt.envs.rem2d.world import DT
from coopt.envs.render import RENDER_MODES

TARGET_BOUND = math.pi + 1.0


class Rem2DEnv(DesignEnv):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1 / DT)}

    def __init__(self, problem, design: Design, length: int, **rendering: Any) -> None:  # problem: Rem2DProblem
        self.problem, self.design = problem, design
        self._world = problem.build_world(design)
        joints = len(self._world.joint_modules)
        super().__init__(joints, TARGET_BOUND, 6 + 2 * joints, length, problem.failure_fitness, **rendering)
        self._best_x = 0.0

    def _start(self) -> np.ndarray:
        self._world = self.problem.build_world(self.design)
        self._best_x = 0.0
        return self._world.observation()

    def _advance(self, action: np.ndarray, t: int) -> Advance:
        world = self._world
        (x,) = world.drive(action[np.newaxis], self.problem.params.motor_gain)
        ended = ends_episode(x)
        if x > EXIT_X:
            fitness = x + (self.length - t) / self.length
        else:
            if x > 0.0:
                self._best_x = x
            fitness = self._best_x
        unstable = None
        if ended:
            unstable = instability(world.body_states())
        elif (t + 1) % CHECK_INTERVAL == 0 or t + 1 == self.length:
            states = world.body_states()
            unstable = instability(states)
            if unstable is None:
                world.extend_ground(states, CHECK_INTERVAL)
        return Advance(world.observation(), fitness, ended, unstable)

    def _frame(self, size: tuple[int, int]) -> np.ndarray:
        return render.draw(self._world, self.problem.terrain, size)
