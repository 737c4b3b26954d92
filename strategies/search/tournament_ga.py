"""Generational GA with tournament selection, as in gym-rem (Veenstra; Nordmoen).

Generation 0 is sampled from the design space; every later generation is
``population`` children, each the mutation (and, with probability
``crossover_rate``, first the crossover) of tournament winners among the last
generation. Offspring replace their parents. Every child is mutated.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs.base import Design, Problem
from strategies.search.base import Search


class TournamentGA(Search):
    name = "tournament_ga"

    def __init__(
        self,
        problem: Problem,
        rng: np.random.Generator,
        population: int = 100,
        tournament_size: int = 4,
        crossover_rate: float = 0.0,
    ) -> None:
        super().__init__(problem, rng)
        if population < 2:
            raise ValueError("search_params.population must be at least 2")
        if not 1 <= tournament_size <= population:
            raise ValueError("search_params.tournament_size must be in [1, population]")
        if not 0.0 <= crossover_rate <= 1.0:
            raise ValueError("search_params.crossover_rate must be in [0, 1]")
        self.population = population
        self.tournament_size = tournament_size
        self.crossover_rate = crossover_rate
        self._parents: list[Design] = []
        self._parent_fitness = np.zeros(0)
        self._asked: list[Design] = []

    def ask(self, budget_used: float) -> list[Design]:
        if not self._parents:
            self._asked = [self.problem.sample_design(self.rng) for _ in range(self.population)]
        else:
            self._asked = [self._child() for _ in range(self.population)]
        return list(self._asked)

    def tell(self, fitnesses: Sequence[float]) -> None:
        if len(fitnesses) != len(self._asked):
            raise ValueError(f"told {len(fitnesses)} fitnesses for a batch of {len(self._asked)}")
        self._parents = self._asked
        self._parent_fitness = np.asarray(fitnesses, dtype=float)
        self._asked = []

    def _child(self) -> Design:
        parent = self._tournament()
        if self.rng.random() < self.crossover_rate:
            parent = self.problem.crossover(parent, self._tournament(), self.rng)
        return self.problem.mutate(parent, self.rng)

    def _tournament(self) -> Design:
        entrants = self.rng.choice(len(self._parents), size=self.tournament_size, replace=False)
        winner = entrants[np.argmax(self._parent_fitness[entrants])]
        return self._parents[winner]
