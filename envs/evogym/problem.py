"""Evogym Walker-v0 as a coopt problem: 5x5 voxel soft robots walking on flat ground.

Design: a 5x5 voxel grid (:mod:`.design`). Control: a policy trained from
scratch by reinforcement learning through :meth:`EvogymProblem.make_env`, the
problem's Gymnasium view (:mod:`.walker`). One step is one Walker-v0 step: one
action, then 30 physics updates (recorded as ``physics_steps``).

quantity = PPO updates (default 1000), length = the PPO rollout in steps
(default 128), as in the study. Episodes themselves are capped at 500 steps.

Failure fitness is -3.0, evogym's own penalty for a step that goes unstable:
a learner that crashes outright scores what upstream gives an exploding body.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np
from pydantic import Field

from coopt.envs.base import Complexity, Design, Problem, redraw
from coopt.envs.evogym import design as encoding
from coopt.envs.evogym.walker import EPISODE_CAP, INSTABILITY_PENALTY, PHYSICS_SUBSTEPS, make_walker
from coopt.envs.params import Params


class EvogymParams(Params):
    """Evogym's mutation, as its GA runs it."""

    mutation_rate: float = Field(0.1, gt=0, le=1, description="the chance that mutation redraws each voxel")
    mutation_attempts: int = Field(
        50, ge=1, description="how many accumulated redraws one mutation tries before giving up on a parent"
    )


class EvogymProblem(Problem):
    """Walker-v0 with evogym's GA design space; its keyword parameters are :class:`EvogymParams`."""

    name = "evogym"
    default_quantity = 1000
    default_length = 128
    quantity_unit = "PPO updates"
    step_unit = "Walker-v0 step (30 physics updates)"
    failure_fitness = INSTABILITY_PENALTY
    default_learner = "ppo"
    default_search = "evogym_ga"
    default_search_params = MappingProxyType({"population": 25})
    episode_cap = EPISODE_CAP
    physics_substeps = PHYSICS_SUBSTEPS

    Params = EvogymParams
    params: EvogymParams

    # -- design space -------------------------------------------------------

    def sample_design(self, rng: np.random.Generator) -> Design:
        return encoding.design_of(encoding.sample_body(rng))

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        """A child of ``design``: evogym's mutation, started again from the parent until it succeeds."""
        return redraw(lambda: self.try_mutate(design, rng), lambda child: True, "valid child")

    def try_mutate(self, design: Design, rng: np.random.Generator) -> Design | None:
        """evogym's mutation exactly: None when all its attempts give invalid bodies.

        That happens often (about a fifth of the time for sampled bodies, which
        are sparse): evogym's GA then picks another random survivor, so the
        GA calls this rather than :meth:`mutate`.
        """
        child = encoding.mutate_body(
            encoding.body_of(design), rng, self.params.mutation_rate, self.params.mutation_attempts
        )
        return None if child is None else encoding.design_of(child)

    def validate(self, design: Design) -> None:
        encoding.body_of(design)

    def design_key(self, design: Design) -> str:
        """evogym's hash of the body, which the GA uses to never train a body twice."""
        return encoding.body_key(encoding.body_of(design))

    def complexity(self, design: Design) -> Complexity:
        """Actuator voxels (the study's controller size), plus non-empty voxels and connections."""
        body = encoding.body_of(design)
        return Complexity(
            value=int(np.isin(body, encoding.ACTUATORS).sum()),
            detail={"voxels": int((body != 0).sum()), "connections": int(encoding.connections(body).shape[1])},
        )

    # -- reinforcement-learning view ----------------------------------------

    def make_env(self, design: Design, length: int | None = None, **rendering: Any) -> gym.Env:
        """A fresh Walker-v0 for ``design``; ``info["unstable"]`` marks an episode the simulator ended.

        Evogym's ``length`` is the PPO rollout, which Walker-v0's episodes do not depend on (they end at
        500 steps, or at the goal, or when the simulation goes unstable), so it changes nothing here; it
        is taken so that every problem's ``make_env`` accepts a spec's knobs. ``rendering``
        (``render_mode="rgb_array"``, ``render_size``) draws the voxels headless (:mod:`.render`)."""
        return make_walker(encoding.body_of(design), **rendering)
