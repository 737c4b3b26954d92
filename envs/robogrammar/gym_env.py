"""The Gymnasium view of a RoboGrammar design: the problem's MuJoCo model and score, one control step at a time.

Action: the target angle of every actuated hinge (``model.nu``), what MPPI
applies, held for ``substeps`` (16) physics steps of 1/240 s by the
problem's position servos; clipped to +-pi (the hinges have no limits and
MPPI's targets are not bounded, so a target beyond pi is clipped here).

Observation (float32, ``nq + nv``): MuJoCo's ``qpos`` (the base's position
and orientation quaternion w, x, y, z, then the hinge angles) and ``qvel``
(the base's linear and angular velocity, then the hinge velocities).

Episode: ``length`` control steps (default 128), rolled out with
``mujoco.rollout`` from the robot at rest, as the problem's
:meth:`~coopt.envs.robogrammar.problem.RoboGrammarProblem.replay` does (in pieces
or at once the trajectory is the same bit for bit: warm starts are off). The
fitness so far is the sum of the objective over the physics steps so far
divided by all ``length x substeps`` of them, and the last step's is the
problem's score of the whole trajectory (:meth:`.simulation.RolloutModel.score`):
its mean, flagged in ``info`` when above the result bound (and then the
penalty unless ``above_bound: keep``). A non-finite state terminates the
episode with the failure fitness -10, as MPPI's training stops.

Render mode ``rgb_array`` (one frame per control step, 15 per second of
simulated time at 16 substeps): :mod:`.render`, MuJoCo's renderer offscreen
on the CPU, the camera following the base; its OpenGL context is made at
the first ``render()`` and freed by ``close()``.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from coopt.envs.base import Design
from coopt.envs.gym_view import Advance, DesignEnv
from coopt.envs.render import RENDER_MODES
from coopt.envs.robogrammar.render import Renderer
from coopt.envs.robogrammar.simulation import STATE, TIMESTEP
from coopt.envs.robogrammar.tasks import task


class RoboGrammarEnv(DesignEnv):
    metadata = {"render_modes": list(RENDER_MODES)}

    def __init__(self, problem, design: Design, length: int, **rendering: Any) -> None:  # problem: RoboGrammarProblem
        self._view = problem.rollout_model(design)
        self._flat = task(problem.params.task).flat
        model = self._view.model
        # one frame per control step: the metadata of this view, whose control step is the problem's
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / (self._view.substeps * TIMESTEP)}
        super().__init__(model.nu, math.pi, model.nq + model.nv, length, problem.failure_fitness, **rendering)
        self._renderer: Renderer | None = None
        self._data = mujoco.MjData(model)
        self._state = self._view.initial_state.copy()
        self._rewards = np.zeros(0)

    def _start(self) -> np.ndarray:
        self._state = self._view.initial_state.copy()
        self._rewards = np.zeros(0)
        return self._observe()

    def _advance(self, action: np.ndarray, t: int) -> Advance:
        view = self._view
        controls = np.broadcast_to(action, (1, view.substeps, action.size))
        states, _ = rollout.rollout(view.model, self._data, self._state[None], controls)
        self._state = states[0, -1].copy()
        chunk = view.rewards(states[0])
        self._rewards = np.concatenate([self._rewards, chunk])
        if not np.isfinite(chunk).all():
            return Advance(self._observe(), view.failure_fitness, unstable="simulation diverged (non-finite state)")
        if t + 1 < self.length:
            return Advance(self._observe(), float(self._rewards.sum()) / (self.length * view.substeps))
        fitness, reason = view.score(self._rewards)
        return Advance(self._observe(), fitness, flag=reason)

    def _frame(self, size: tuple[int, int]) -> np.ndarray:
        if self._renderer is None:
            self._renderer = Renderer(self._view.model, size, checker=self._flat)
        return self._renderer.draw(self._state, STATE)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    def _observe(self) -> np.ndarray:
        model = self._view.model
        return self._state[1 : 1 + model.nq + model.nv]  # mjSTATE_FULLPHYSICS: time, qpos, qvel, ...
