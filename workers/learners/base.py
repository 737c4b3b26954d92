"""The Learner contract: train a controller for one design from scratch.

A learner is a generator so a worker can stream progress while it trains:
it yields :class:`TrainingProgress` items and finally one
:class:`TrainingOutcome`. It must never charge more than
``allowance(problem, quantity, length)`` steps.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from envs.base import Design, ParametricProblem, Problem


@dataclass(frozen=True)
class TrainingProgress:
    steps: int
    physics_steps: int
    best_fitness: float


@dataclass(frozen=True)
class TrainingOutcome:
    """Fitness of the trained controller, its cost, and the controller itself (JSON-able)."""

    fitness: float
    steps: int
    physics_steps: int
    controller: dict[str, Any]
    failed: bool = False
    failure_reason: str | None = None


class Learner(ABC):
    name: ClassVar[str]

    @abstractmethod
    def allowance(self, problem: Problem, quantity: int, length: int) -> int:
        """Upper bound on the steps (problem unit) one training may charge."""

    @abstractmethod
    def train(
        self, problem: Problem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        """Train from scratch; yield progress, then exactly one outcome."""


class Episodes:
    """Runs the episodes of one parametric training and keeps its books.

    Episode ``k`` uses seed ``seed + 1 + k``; steps and physics steps add up;
    the best episode is kept (any episode that did not fail beats every failed
    one, so a design is only flagged failed when no episode ran cleanly).
    """

    def __init__(self, problem: ParametricProblem, design: Design, length: int, seed: int) -> None:
        self.problem, self.design, self.length, self.seed = problem, design, length, seed
        self.count = self.steps = self.physics_steps = 0
        self.best_fitness = -np.inf
        self.best_params = np.zeros(0)
        self.best_failed = True
        self.best_reason: str | None = None

    def run(self, params: np.ndarray) -> float:
        """Simulate one episode with ``params``; its fitness."""
        result = self.problem.episode(self.design, params, self.length, self.seed + 1 + self.count)
        self.count += 1
        self.steps += result.steps
        self.physics_steps += result.physics_steps
        if (self.best_failed and not result.failed) or (
            result.failed == self.best_failed and result.fitness > self.best_fitness
        ):
            self.best_fitness, self.best_params = result.fitness, params
            self.best_failed, self.best_reason = result.failed, result.reason
        return result.fitness

    def progress(self) -> TrainingProgress:
        return TrainingProgress(self.steps, self.physics_steps, self.best_fitness)

    def outcome(self, learner: str) -> TrainingOutcome:
        return TrainingOutcome(
            fitness=self.best_fitness,
            steps=self.steps,
            physics_steps=self.physics_steps,
            controller={"learner": learner, "params": self.best_params.tolist()},
            failed=self.best_failed,
            failure_reason=self.best_reason,
        )


class ParametricLearner(Learner):
    """A black-box optimiser over controller parameters in [0, 1]^n, one episode per evaluation.

    quantity = episodes, length = steps per episode, so the allowance is
    exactly quantity x length. A design without parameters gets one episode
    (nothing to optimise; it shows how the passive body fares).
    """

    def allowance(self, problem: Problem, quantity: int, length: int) -> int:
        return quantity * length

    def train(
        self, problem: ParametricProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        episodes = Episodes(problem, design, length, seed)
        n = problem.n_params(design)
        if n == 0:
            episodes.run(np.zeros(0))
        else:
            rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
            yield from self.optimise(episodes, n, quantity, rng)
        yield episodes.outcome(self.name)

    @abstractmethod
    def optimise(
        self, episodes: Episodes, n: int, quantity: int, rng: np.random.Generator
    ) -> Iterator[TrainingProgress]:
        """Spend exactly ``quantity`` calls of ``episodes.run``, yielding progress now and then."""
