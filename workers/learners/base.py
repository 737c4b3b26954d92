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

from envs.base import Design, EpisodeResult, Problem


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


class BestEpisode:
    """Best episode so far, for learners over parametric controllers.

    Any episode that did not fail beats every failed one, so a design is only
    flagged failed when no episode of its training ran cleanly.
    """

    def __init__(self) -> None:
        self.fitness = -np.inf
        self.params = np.zeros(0)
        self.failed = True
        self.reason: str | None = None

    def offer(self, result: EpisodeResult, params: np.ndarray) -> None:
        if (self.failed and not result.failed) or (
            result.failed == self.failed and result.fitness > self.fitness
        ):
            self.fitness = result.fitness
            self.params = params
            self.failed = result.failed
            self.reason = result.reason
