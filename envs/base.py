"""The Problem contract: what every co-design problem offers the rest of coopt.

A problem is a design space (sample, mutate, optionally cross over, validate),
a complexity measure, and one or more *views* through which learners train a
controller for a design. Designs are plain JSON-able dicts so they can travel
in tasks, live in SQLite and be written to Parquet without custom codecs.
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from coopt.envs.params import Configurable

Design = dict[str, Any]


MAX_REDRAWS = 10_000


def redraw(draw: Callable[[], Design | None], accept: Callable[[Design], bool], what: str) -> Design:
    """The first child ``draw()`` gives that ``accept`` takes (None: the draw gave up), of at most
    :data:`MAX_REDRAWS` draws. A mutation redrawn until it changes something would otherwise loop
    for ever at rates above 0 but far too low to change anything (at submission too, where the
    contract check mutates a design)."""
    for _ in range(MAX_REDRAWS):
        child = draw()
        if child is not None and accept(child):
            return child
    raise RuntimeError(f"{MAX_REDRAWS:,} draws gave no {what}: the mutation rates are too low to change a design")


class InvalidDesign(ValueError):
    """A design that breaks the problem's rules; the message says which rule."""


@dataclass(frozen=True)
class Complexity:
    """The study's complexity measure plus the problem's other measures.

    ``value`` is the number of independently controlled joints or actuators
    (the study's measure); ``detail`` holds other counts (modules, links...).
    """

    value: int
    detail: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one simulated episode.

    ``steps`` is counted in the problem's step unit (what the ledger charges);
    ``physics_steps`` is the raw number of physics solver steps taken.
    A failed episode (NaN, runaway velocities) carries the problem's penalty
    fitness and a reason, so the run can go on and the row can be flagged.
    """

    fitness: float
    steps: int
    physics_steps: int
    failed: bool = False
    reason: str | None = None


class Problem(Configurable, ABC):
    """A co-design problem: design space, complexity and defaults.

    ``default_quantity`` is how much optimisation a controller gets per design
    (the knob the study's "budget per design" reduces), ``default_length`` the
    episode length in steps. ``failure_fitness`` is the documented penalty for
    a design whose simulation blows up. ``default_learner``, ``default_search``
    and ``default_search_params`` are what a spec gets when it names none (a
    problem without them needs the spec to name its learner and search).

    Views: a problem offers the ones its learners need - ``ParametricProblem``
    (CMA-ES, DE), ``make_env(design, length)`` returning a Gymnasium ``Env`` (PPO, and
    any RL library through ``coopt.make_env``), ``rollout_model(design)`` (MPPI).

    Its keyword parameters (a spec's ``problem_params``) are its ``Params`` model
    (:class:`~coopt.envs.params.Configurable`).
    """

    name: ClassVar[str]
    default_quantity: ClassVar[int]
    default_length: ClassVar[int]
    quantity_unit: ClassVar[str]
    step_unit: ClassVar[str]
    failure_fitness: ClassVar[float]
    default_learner: ClassVar[str | None] = None
    default_search: ClassVar[str | None] = None
    default_search_params: ClassVar[Mapping[str, Any]] = MappingProxyType({})

    @abstractmethod
    def sample_design(self, rng: np.random.Generator) -> Design:
        """A random valid design."""

    @abstractmethod
    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        """A mutated copy of ``design`` (the input is never modified)."""

    def crossover(self, a: Design, b: Design, rng: np.random.Generator) -> Design:
        """A child of ``a`` and ``b``; problems without crossover raise."""
        raise NotImplementedError(f"problem {self.name!r} has no crossover")

    @abstractmethod
    def validate(self, design: Design) -> None:
        """Raise :class:`InvalidDesign` naming the broken rule, else return."""

    def is_valid(self, design: Design) -> bool:
        try:
            self.validate(design)
        except InvalidDesign:
            return False
        return True

    @abstractmethod
    def complexity(self, design: Design) -> Complexity:
        """The study's complexity of ``design`` and the problem's other counts."""

    def design_key(self, design: Design) -> str:
        """A stable hash of the design, used for uniqueness checks."""
        blob = json.dumps(design, sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(blob.encode()).hexdigest()[:16]


class ParametricProblem(Problem):
    """The view for parametric controllers (CMA-ES, DE over sinusoid parameters).

    Controller parameters are a flat vector in [0, 1]^n_params(design).
    """

    @abstractmethod
    def n_params(self, design: Design) -> int:
        """Number of controller parameters for ``design``."""

    @abstractmethod
    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        """Simulate ``length`` steps of ``design`` driven by ``params``."""

    def episode_charge(self, length: int) -> int:
        """Steps charged for one whole episode of ``length``: ``length`` unless the
        study's accounting for the problem charged more (gym-rem 2D: ``length + 1``)."""
        return length

    def controller_targets(self, design: Design, params: np.ndarray, length: int) -> np.ndarray:
        """The actions of the problem's Gymnasium view (``make_env(design, length)``) that the
        controller ``params`` takes at each of ``length`` steps, ``(length, actions)``: played in the
        view they replay ``episode(design, params, length, seed)`` (how ``coopt render`` replays a
        logged controller). Optional: a problem without it cannot be replayed step by step."""
        raise NotImplementedError(f"problem {self.name!r} does not give its controllers' targets step by step")
