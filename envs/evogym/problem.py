"""Evogym as a coopt problem: voxel soft robots on any of evogym's tasks, Walker-v0 by default.

Task: ``task``, one of evogym's 32 registered env ids (:mod:`.tasks`); the
study's is Walker-v0 (flat ground), and a spec without ``task`` runs it.
Design: a voxel grid, 5x5 unless ``body_shape`` says otherwise (:mod:`.design`).
Control: a policy trained from scratch by reinforcement learning through
:meth:`EvogymProblem.make_env`, the problem's Gymnasium view (:mod:`.env`),
whose observations and actions are the task's own. One step is one env step:
one action, then 30 physics updates (recorded as ``physics_steps``).

quantity = PPO updates (default 1000), length = the PPO rollout in steps
(default 128), as in the study. Episodes themselves are capped by the task
(evogym's ``max_episode_steps``: 500 for Walker-v0, 300 to 1000 for the others).

Failure fitness is -3.0, evogym's own penalty for a step that goes unstable:
a learner that crashes outright scores what upstream gives an exploding body.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Annotated, Any

import gymnasium as gym
import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from coopt.envs.base import Complexity, Design, Problem, redraw
from coopt.envs.evogym import design as encoding
from coopt.envs.evogym.env import INSTABILITY_PENALTY, PHYSICS_SUBSTEPS, make_task_env
from coopt.envs.evogym.tasks import STUDY_TASK, Task, misfit, task_spec
from coopt.envs.params import Params

Side = Annotated[int, Field(ge=1, le=32)]


class EvogymParams(Params):
    """The task, the body's grid, and evogym's mutation as its GA runs it."""

    task: Task = Field(
        STUDY_TASK,
        description=(
            "the evogym task (its registered env id) the robots are trained on; its world, observations, reward,"
            " episode ends and cap are evogym's (docs/tasks.md); Walker-v0 is the study's"
        ),
    )
    body_shape: tuple[Side, Side] = Field(
        encoding.SHAPE,
        strict=False,  # [rows, columns] from JSON or YAML; each side still a strict int
        description="the body's voxel grid as [rows, columns], evogym's structure_shape (its examples use 5x5)",
    )

    mutation_rate: float = Field(0.1, gt=0, le=1, description="the chance that mutation redraws each voxel")
    mutation_attempts: int = Field(
        50, ge=1, description="how many accumulated redraws one mutation tries before giving up on a parent"
    )

    @field_validator("body_shape")
    @classmethod
    def _the_body_fits_the_task(cls, shape: tuple[int, int], info: ValidationInfo) -> tuple[int, int]:
        # every task takes evogym's 5x5 (tests/test_evogym_tasks.py); another grid is checked here
        task = info.data.get("task")
        if shape != encoding.SHAPE and task is not None and (reason := misfit(task, shape)):
            raise ValueError(reason)
        return shape


class EvogymProblem(Problem):
    """An evogym task with evogym's GA design space; its keyword parameters are :class:`EvogymParams`."""

    name = "evogym"
    default_quantity = 1000
    default_length = 128
    quantity_unit = "PPO updates"
    step_unit = "task env step (30 physics updates)"
    failure_fitness = INSTABILITY_PENALTY
    default_learner = "ppo"
    default_search = "evogym_ga"
    default_search_params = MappingProxyType({"population": 25})
    physics_substeps = PHYSICS_SUBSTEPS

    Params = EvogymParams
    params: EvogymParams

    @property
    def episode_cap(self) -> int:
        """The task's own cap on an episode's steps (Walker-v0's 500)."""
        return task_spec(self.params.task).episode_cap

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        return encoding.design_of(encoding.sample_body(rng, self.params.body_shape))

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        """A child of ``design``: evogym's mutation, started again from the parent until it succeeds."""
        return redraw(lambda: self.try_mutate(design, rng), lambda child: True, "valid child")

    def try_mutate(self, design: Design, rng: np.random.Generator) -> Design | None:
        """evogym's mutation exactly: None when all its attempts give invalid bodies.

        That happens often (about a fifth of the time for sampled bodies, which
        are sparse): evogym's GA then picks another random survivor, so the
        GA calls this rather than :meth:`mutate`.
        """
        child = encoding.mutate_body(self.body(design), rng, self.params.mutation_rate, self.params.mutation_attempts)
        return None if child is None else encoding.design_of(child)

    def body(self, design: Design) -> np.ndarray:
        """The design's body, checked against evogym's rules and this problem's ``body_shape``."""
        return encoding.body_of(design, self.params.body_shape)

    def validate(self, design: Design) -> None:
        self.body(design)

    def design_key(self, design: Design) -> str:
        """evogym's hash of the body, which the GA uses to never train a body twice."""
        return encoding.body_key(self.body(design))

    def complexity(self, design: Design) -> Complexity:
        """Actuator voxels (the study's controller size), plus non-empty voxels and connections."""
        body = self.body(design)
        return Complexity(
            value=int(np.isin(body, encoding.ACTUATORS).sum()),
            detail={"voxels": int((body != 0).sum()), "connections": int(encoding.connections(body).shape[1])},
        )

    # -- reinforcement-learning view ----------------------------------------

    def make_env(self, design: Design, length: int | None = None, **rendering: Any) -> gym.Env:
        """A fresh env of the task for ``design``; ``info["unstable"]`` marks an episode the simulator ended.

        Evogym's ``length`` is the PPO rollout, which the task's episodes do not depend on (Walker-v0's
        end at 500 steps, or at the goal, or when the simulation goes unstable), so it changes nothing
        here; it is taken so that every problem's ``make_env`` accepts a spec's knobs. ``rendering``
        (``render_mode="rgb_array"``, ``render_size``) draws the voxels headless (:mod:`.render`)."""
        return make_task_env(self.params.task, self.body(design), **rendering)
