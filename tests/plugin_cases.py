"""Plug-ins that break the contract, each in one way, named by tests/test_plugins.py as ``tests.plugin_cases:Name``.

Each problem is gym-rem 2D (a real problem) with one thing wrong, so the
only reason a spec naming it can fail is that one thing.
"""

from __future__ import annotations

import numpy as np

from coopt.envs.base import Design, ParametricProblem
from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.workers.learners.cmaes import CMAES


class NumpyDesign(Rem2DProblem):
    """Its designs carry a numpy float32, which JSON cannot hold."""

    def sample_design(self, rng: np.random.Generator) -> Design:
        return {**super().sample_design(rng), "weight": np.float32(1.5)}


class Float64Design(Rem2DProblem):
    """Its designs carry a numpy float64: JSON writes it (a float subclass) but gives back a float."""

    def sample_design(self, rng: np.random.Generator) -> Design:
        return {**super().sample_design(rng), "weight": np.float64(1.5)}


class TupleDesign(Rem2DProblem):
    """Its designs hold a tuple: JSON gives a list back, so a worker would see another design."""

    def sample_design(self, rng: np.random.Generator) -> Design:
        return {**super().sample_design(rng), "span": (1, 2)}


class TextLength(Rem2DProblem):
    default_length = "424"  # type: ignore[assignment]


class NoEpisode(ParametricProblem):
    """Declares the parametric view but implements none of it."""

    name = "no_episode"


class BrokenMutation(Rem2DProblem):
    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        raise RuntimeError("mutation not written yet")


class NoDefaults(Rem2DProblem):
    default_learner = None
    default_search = None


class FloatAllowance(CMAES):
    """A learner whose allowance is not a whole number of steps."""

    def allowance(self, problem, quantity: int, length: int) -> int:
        return quantity * length * 0.5  # type: ignore[return-value]


class NotASearch:
    """Has the methods of a search but is not one."""

    name = "not_a_search"

    def ask(self, budget_used: float) -> list[Design]:
        return []

    def tell(self, fitnesses) -> None:
        pass


class SmallGA(TournamentGA):
    """A search plug-in that is fine: the tournament GA under another name."""

    name = "small_ga"
