"""evogym's GA (Bhatia et al. 2021), with survival driven by the step budget as in the study.

Generation 0 is ``population`` unique random designs. After each generation
the best ``survivors(budget_used)`` of the population survive: the fraction
falls linearly from ``high_survival`` (60%) to 0% as the run's search budget
is spent, never fewer than 2 (upstream counts evaluations; the study counts
steps). As in the study, ``budget_used`` is the search budget spent when the
generation *started*, before its designs were trained: the study computes the
survivor count at the top of its generation loop and applies it after
training (other_repos/evogym/examples/ga/run.py:155-156, 237), so the 25 random
designs of generation 0 always leave 15 survivors. The rest of the population is refilled with children, each a mutation
of a uniformly random survivor that must be a body never seen before in the
run (by the problem's hash). A problem whose mutation can give up on a parent
offers ``try_mutate`` (returning None then), as evogym's does; the GA then
draws another survivor, as upstream. Otherwise ``mutate`` is used. Survivors keep their fitness and are not
retrained, so :meth:`ask` returns only the new children.

``initial_designs`` optionally seeds generation 0 with given designs (the rest
is sampled); each is validated, so a bad body in a spec fails at the door.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from coopt.envs.base import Design, InvalidDesign, Problem
from coopt.envs.params import Params
from coopt.strategies.search.base import Search


def survivors(population: int, budget_used: float, high_survival: float = 0.6, minimum: int = 2) -> int:
    """How many of the population survive once ``budget_used`` (0..1) of the search budget is spent.

    At most ``population - 1``: every generation trains at least one child, or
    the search would stall.
    """
    fraction = high_survival * (1.0 - min(max(budget_used, 0.0), 1.0))
    return min(population - 1, max(minimum, math.ceil(population * fraction)))


class EvogymGAParams(Params):
    """evogym's GA settings; the defaults are the study's."""

    population: int = Field(25, ge=3, description="designs per generation (at least 2 survivors and a child)")
    high_survival: float = Field(
        0.6, ge=0, lt=1, description="the share that survives the first generation, falling linearly to 0"
    )
    initial_designs: list[dict[str, Any]] = Field(
        [], description="designs that seed generation 0 (the rest is sampled), each validated by the problem"
    )

    @field_validator("initial_designs")
    @classmethod
    def _fit_the_population(cls, designs: list[dict[str, Any]], info: ValidationInfo) -> list[dict[str, Any]]:
        population = info.data.get("population")
        if population is not None and len(designs) > population:
            raise ValueError(f"{len(designs)} designs for a population of {population}")
        return designs


class EvogymGA(Search):
    name = "evogym_ga"

    Params = EvogymGAParams
    params: EvogymGAParams

    def __init__(self, problem: Problem, rng: np.random.Generator, **params: Any) -> None:
        super().__init__(problem, rng, **params)
        self._seen: set[str] = set()
        initial_designs = self.params.initial_designs
        for i, design in enumerate(initial_designs):
            try:
                problem.validate(design)
            except InvalidDesign as err:
                raise ValueError(f"search_params.initial_designs.{i}: {err}") from None
            key = problem.design_key(design)
            if key in self._seen:
                raise ValueError(f"search_params.initial_designs.{i}: repeats an earlier design")
            self._seen.add(key)
        self._initial = copy.deepcopy(list(initial_designs))
        self._members: list[Design] = []  # the current population, fitnesses known
        self._fitness: list[float] = []
        self._asked: list[Design] = []
        self._started = False
        self._generation_start = 0.0  # budget_used when the generation being told was asked

    def ask(self, budget_used: float) -> list[Design]:
        if not self._started:
            self._started = True
            sampled = [
                self._new(self.problem.sample_design) for _ in range(self.params.population - len(self._initial))
            ]
            self._asked = self._initial + sampled
        else:
            keep = survivors(self.params.population, self._generation_start, self.params.high_survival)
            order = sorted(range(len(self._members)), key=lambda i: self._fitness[i], reverse=True)[:keep]
            self._members = [self._members[i] for i in order]
            self._fitness = [self._fitness[i] for i in order]
            self._asked = [self._new(self._child) for _ in range(self.params.population - keep)]
        self._generation_start = budget_used
        return list(self._asked)

    def tell(self, fitnesses: Sequence[float]) -> None:
        if len(fitnesses) != len(self._asked):
            raise ValueError(f"told {len(fitnesses)} fitnesses for a batch of {len(self._asked)}")
        self._members += self._asked
        self._fitness += [float(f) for f in fitnesses]
        self._asked = []

    def _child(self, rng: np.random.Generator) -> Design:
        """Mutate random survivors until one mutation succeeds (evogym's may give up on a parent)."""
        try_mutate = getattr(self.problem, "try_mutate", self.problem.mutate)
        child = None
        while child is None:
            parent = self._members[int(rng.integers(len(self._members)))]
            child = try_mutate(parent, rng)
        return child

    def _new(self, make: Callable[[np.random.Generator], Design]) -> Design:
        """A design from ``make(rng)`` whose hash the run has not seen yet."""
        while True:
            design = make(self.rng)
            key = self.problem.design_key(design)
            if key not in self._seen:
                self._seen.add(key)
                return design
