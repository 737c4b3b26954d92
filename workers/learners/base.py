"""The Learner contract: train a controller for one design from scratch.

A learner is a generator so a worker can stream progress while it trains:
it yields :class:`TrainingProgress` items and finally one
:class:`TrainingOutcome`. It must never charge more than
``allowance(problem, quantity, length)`` steps.

Two optional abilities, declared by class attributes:

- ``resumable``: ``train(..., resume=state)`` continues the training whose
  outcome carried ``state`` up to the new ``quantity``, charging only the new
  steps, and reaches exactly what one uninterrupted training of ``quantity``
  with the same seed reaches (successive halving's promotions).
- ``stoppable``: ``train(..., stop=predicate)`` ends the training at the first
  point for which ``predicate(progress)`` is true and returns what it reached,
  with the steps it used, ``stopped_early`` and its ``curve`` (early stopping).
  Parametric learners check after every episode (not only at the progress
  they yield once per generation), so a training shorter than one CMA-ES
  generation can stop too.

Parametric learners resume by *replay*: their state is the list of every
fitness their optimiser was told, plus the best episode; resuming rebuilds
the optimiser from the same seed and tells it the recorded fitnesses instead
of simulating those episodes again. Nothing of the optimiser's internals is
serialised, so the continuation is exact for any optimiser whose decisions
follow from its seed and what it is told (pycma, nevergrad), including a
partial last generation (the replayed episodes of a generation that was cut
are simply its first members again).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from coopt.envs.base import Design, ParametricProblem, Problem
from coopt.envs.params import Configurable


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
    stopped_early: bool = False
    resume: dict[str, Any] | None = None  # what a resumable learner continues from
    curve: list[tuple[int, float]] | None = None  # (steps, best so far), finer than the progress it yields


Stop = Callable[[TrainingProgress], bool]


@dataclass(frozen=True)
class Policy:
    """A trained controller as the actions it takes in the problem's Gymnasium view: ``act(observation,
    step)`` is the action at 0-based ``step``; ``length`` the most steps it was scored on, which is the
    ``length`` the view's ``make_env`` takes (the view's episode may end sooner)."""

    act: Callable[[np.ndarray, int], np.ndarray]
    length: int


class StopTraining(Exception):
    """Raised inside a training when its stop predicate fires; the learner returns what it reached."""


class Learner(Configurable, ABC):
    """``requires`` names the problem attributes this learner's view of a problem uses
    (checked at submission, so a learner never meets a problem it cannot train). Its keyword
    parameters (a spec's ``learner_params``) are its ``Params`` model."""

    name: ClassVar[str]
    resumable: ClassVar[bool] = False
    stoppable: ClassVar[bool] = False
    requires: ClassVar[tuple[str, ...]] = ()

    @abstractmethod
    def allowance(self, problem: Problem, quantity: int, length: int) -> int:
        """Upper bound on the steps (problem unit) one training may charge."""

    @abstractmethod
    def train(
        self, problem: Problem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        """Train from scratch; yield progress, then exactly one outcome."""

    def policy(self, problem: Problem, design: Design, controller: dict[str, Any], length: int) -> Policy:
        """The outcome's ``controller`` (trained at ``length``) as a :class:`Policy` whose episode in the
        problem's Gymnasium view scores the outcome's fitness (``coopt render`` replays it so).
        Optional: a learner without it cannot have its controllers replayed."""
        raise NotImplementedError(f"learner {self.name!r} cannot replay its controllers step by step")


class Episodes:
    """Runs the episodes of one parametric training and keeps its books.

    Episode ``k`` uses seed ``seed + 1 + k``; steps and physics steps add up;
    the best episode is kept (any episode that did not fail beats every failed
    one, so a design is only flagged failed when no episode ran cleanly).

    With ``replay`` (a previous outcome's ``resume`` state) the first episodes
    are not simulated: ``run`` returns their recorded fitnesses, charges
    nothing, and the best episode starts as the recorded one.
    """

    def __init__(
        self,
        problem: ParametricProblem,
        design: Design,
        length: int,
        seed: int,
        replay: dict[str, Any] | None = None,
        stop: Stop | None = None,
        quantity: int = 0,
    ) -> None:
        self.problem, self.design, self.length, self.seed = problem, design, length, seed
        self.count = self.steps = self.physics_steps = 0
        self.best_fitness = -np.inf
        self.best_params = np.zeros(0)
        self.best_failed = True
        self.best_reason: str | None = None
        self.fitnesses: list[float] = []
        self.curve: list[tuple[int, float]] = []  # (steps, best fitness) after each simulated episode
        self._stop, self._quantity = stop, quantity
        self._replay: list[float] = []
        if replay is not None:
            self._replay = [float(f) for f in replay["fitnesses"]]
            self.best_fitness = float(replay["best_fitness"])
            self.best_params = np.asarray(replay["best_params"], dtype=float)
            self.best_failed, self.best_reason = bool(replay["best_failed"]), replay["best_reason"]

    def run(self, params: np.ndarray) -> float:
        """Simulate one episode with ``params`` (or replay a recorded one); its fitness."""
        if self.count < len(self._replay):
            fitness = self._replay[self.count]
            self.count += 1
            self.fitnesses.append(fitness)
            return fitness
        result = self.problem.episode(self.design, params, self.length, self.seed + 1 + self.count)
        self.count += 1
        self.fitnesses.append(float(result.fitness))
        self.steps += result.steps
        self.physics_steps += result.physics_steps
        if (self.best_failed and not result.failed) or (
            result.failed == self.best_failed and result.fitness > self.best_fitness
        ):
            self.best_fitness, self.best_params = result.fitness, params
            self.best_failed, self.best_reason = result.failed, result.reason
        self.curve.append((self.steps, float(self.best_fitness)))
        if self._stop is not None and self.count < self._quantity and self._stop(self.progress()):
            raise StopTraining
        return result.fitness

    def progress(self) -> TrainingProgress:
        return TrainingProgress(self.steps, self.physics_steps, self.best_fitness)

    def outcome(self, learner: str, stopped_early: bool = False) -> TrainingOutcome:
        return TrainingOutcome(
            fitness=self.best_fitness,
            steps=self.steps,
            physics_steps=self.physics_steps,
            controller={"learner": learner, "params": self.best_params.tolist()},
            failed=self.best_failed,
            failure_reason=self.best_reason,
            stopped_early=stopped_early,
            curve=self.curve,
            resume={
                "fitnesses": self.fitnesses,
                "best_fitness": self.best_fitness,
                "best_params": self.best_params.tolist(),
                "best_failed": self.best_failed,
                "best_reason": self.best_reason,
            },
        )


class ParametricLearner(Learner):
    """A black-box optimiser over controller parameters in [0, 1]^n, one episode per evaluation.

    quantity = episodes, length = steps per episode, so the allowance is
    exactly quantity x the problem's charge for one episode of that length
    (``length``, or the study's ``length + 1`` on gym-rem 2D). A design without
    parameters gets one episode (nothing to optimise; it shows how the passive
    body fares). Resumable by replay and stoppable at any progress point (see
    the module docstring).
    """

    resumable = True
    stoppable = True
    requires = ("n_params", "episode", "episode_charge")

    def allowance(self, problem: ParametricProblem, quantity: int, length: int) -> int:
        return quantity * problem.episode_charge(length)

    def train(
        self,
        problem: ParametricProblem,
        design: Design,
        quantity: int,
        length: int,
        seed: int,
        resume: dict[str, Any] | None = None,
        stop: Stop | None = None,
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        episodes = Episodes(problem, design, length, seed, resume, stop, quantity)
        n = problem.n_params(design)
        stopped = False
        try:
            if n == 0:
                episodes.run(np.zeros(0))
            else:
                rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
                yield from self.optimise(episodes, n, quantity, rng)
        except StopTraining:
            stopped = True
            yield episodes.progress()
        yield episodes.outcome(self.name, stopped_early=stopped)

    def policy(self, problem: ParametricProblem, design: Design, controller: dict[str, Any], length: int) -> Policy:
        """The best episode's parameters as the problem's joint targets, step by step (``controller_targets``)."""
        targets = problem.controller_targets(design, np.asarray(controller["params"], dtype=float), length)
        return Policy(lambda observation, step: targets[step], length)

    @abstractmethod
    def optimise(
        self, episodes: Episodes, n: int, quantity: int, rng: np.random.Generator
    ) -> Iterator[TrainingProgress]:
        """Spend exactly ``quantity`` calls of ``episodes.run``, yielding progress now and then."""
