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

import numpy as np

from coopt.envs.base import Design, Problem
from coopt.strategies.search.base import Search


class TournamentGA(Search):
    name = "tournament_ga"

    def __init__(
        self,
        problem: Problem,
        rng: np.random.Generator,
        population: int = 100,
        tournament_size: int = 4,
        crossover_rate: float = 0.0,
        select_initial: bool = True,
    ) -> None:
        super().__init__(problem, rng)
        if population < 2:
            raise ValueError("search_params.population must be at least 2")
        if not 1 <= tournament_size <= population:
            raise ValueError("search_params.tournament_size must be in [1, population]")
        if not 0.0 <= crossover_rate <= 1.0:
            raise ValueError("search_params.crossover_rate must be in [0, 1]")
        if not isinstance(select_initial, bool):
            raise ValueError("search_params.select_initial must be true or false")
        self.population = population
        self.tournament_size = tournament_size
        self.crossover_rate = crossover_rate
        self.select_initial = select_initial
        self._generation = 0  # of the last batch told
        self._parents: list[Design] = []
        self._parent_fitness = np.zeros(0)
        self._asked: list[Design] = []

    def ask(self, budget_used: float) -> list[Design]:
        if not self._parents:
            self._asked = [self.problem.sample_design(self.rng) for _ in range(self.population)]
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
        if self._generation == 1 and not self.select_initial:
            parents = list(self._parents)
        else:
            parents = [self._tournament() for _ in range(self.population)]
        for i in range(1, len(parents), 2):
            if self.rng.random() < self.crossover_rate:
                a, b = parents[i - 1], parents[i]
                parents[i - 1], parents[i] = (
                    self.problem.crossover(a, b, self.rng),
                    self.problem.crossover(b, a, self.rng),
                )
        return [self.problem.mutate(parent, self.rng) for parent in parents]

    def _tournament(self) -> Design:
        entrants = self.rng.integers(len(self._parents), size=self.tournament_size)
        winner = entrants[np.argmax(self._parent_fitness[entrants])]
        return self._parents[winner]
