"""Generational GA with tournament selection, as in gym-rem 2D (Veenstra) and 3D (Nordmoen).

Both studies' loops are DEAP's, and this search is that loop in ask/tell form:

- Generation 0 is ``population`` designs sampled from the design space.
- Every later generation is ``population`` children of the last evaluated
  generation (offspring replace their parents, no elitism): parents are
  chosen by ``population`` tournaments, each the best of ``tournament_size``
  contestants drawn uniformly *with replacement* (DEAP's ``selTournament``:
  ``selRandom`` is ``random.choice`` ``tournsize`` times; ties go to the
  first contestant drawn). Consecutive parents (0, 1), (2, 3), ... are
  paired, and with probability ``crossover_rate`` a pair is replaced by its
  two crossover children (DEAP's ``varAnd``); then every child is mutated
  (the studies' mutation probability is 1).
- ``select_initial`` (True) says whether the first children also come from
  tournaments. gym-rem 2D selects and then varies, every generation
  including the first (ModularER_2D/REM2D_main.py:424-442). gym-rem 3D
  varies and then selects (modular_er/ea/single.py:101-119: ``varAnd`` on the
  population, evaluation, then ``selTournament`` on the offspring), so its
  first children are the random generation itself varied in turn, one child
  per random design, and its fitnesses select nothing: ``select_initial:
  false``. From the second children on the two loops are the same.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from coopt.envs.base import Design, Problem
from coopt.envs.params import Params
from coopt.strategies.search.base import Search


class TournamentGAParams(Params):
    """The tournament GA's settings (the problems give the study's: rem2d 100 and 4, rem3d 100, 2, 0.05)."""

    population: int = Field(100, ge=2, description="designs per generation")
    tournament_size: int = Field(
        4,
        ge=1,
        description="contestants drawn with replacement for each tournament, whose best is a parent (at most population)",
    )
    crossover_rate: float = Field(
        0.0, ge=0, le=1, description="the chance that a pair of parents is replaced by its two crossover children"
    )
    select_initial: bool = Field(
        True,
        description=(
            "whether the first children also come from tournaments (gym-rem 2D); false: they are generation 0"
            " itself varied, one child per random design (gym-rem 3D)"
        ),
    )

    @field_validator("tournament_size")
    @classmethod
    def _within_the_population(cls, size: int, info: ValidationInfo) -> int:
        population = info.data.get("population")
        if population is not None and size > population:
            raise ValueError(f"must be in [1, population], got {size} for a population of {population}")
        return size


class TournamentGA(Search):
    name = "tournament_ga"

    Params = TournamentGAParams
    params: TournamentGAParams

    def __init__(self, problem: Problem, rng: np.random.Generator, **params: Any) -> None:
        super().__init__(problem, rng, **params)
        self._generation = 0  # of the last batch told
        self._parents: list[Design] = []
        self._parent_fitness = np.zeros(0)
        self._asked: list[Design] = []

    def ask(self, budget_used: float) -> list[Design]:
        if not self._parents:
            self._asked = [self.problem.sample_design(self.rng) for _ in range(self.params.population)]
        else:
            self._asked = self._children()
        return list(self._asked)

    def tell(self, fitnesses: Sequence[float]) -> None:
        if len(fitnesses) != len(self._asked):
            raise ValueError(f"told {len(fitnesses)} fitnesses for a batch of {len(self._asked)}")
        self._parents = self._asked
        self._parent_fitness = np.asarray(fitnesses, dtype=float)
        self._asked = []
        self._generation += 1

    def _children(self) -> list[Design]:
        if self._generation == 1 and not self.params.select_initial:
            parents = list(self._parents)
        else:
            parents = [self._tournament() for _ in range(self.params.population)]
        for i in range(1, len(parents), 2):
            if self.rng.random() < self.params.crossover_rate:
                a, b = parents[i - 1], parents[i]
                parents[i - 1], parents[i] = (
                    self.problem.crossover(a, b, self.rng),
                    self.problem.crossover(b, a, self.rng),
                )
        return [self.problem.mutate(parent, self.rng) for parent in parents]

    def _tournament(self) -> Design:
        entrants = self.rng.integers(len(self._parents), size=self.params.tournament_size)
        winner = entrants[np.argmax(self._parent_fitness[entrants])]
        return self._parents[winner]
