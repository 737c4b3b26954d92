"""A cheap problem with a known optimum, for testing strategies without a simulator.

A design is a vector of ``size`` numbers in [0, 1]; its best controller is the
design itself, so fitness rises with how many episodes the learner gets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopt.envs.base import Complexity, Design, EpisodeResult, InvalidDesign, ParametricProblem


class VectorProblem(ParametricProblem):
    name = "vector"
    default_quantity = 40
    default_length = 100
    quantity_unit = "episodes"
    step_unit = "fake step"
    failure_fitness = -100.0

    def __init__(self, size: int = 3) -> None:
        self.size = size

    def sample_design(self, rng: np.random.Generator) -> Design:
        return {"genes": rng.uniform(0, 1, self.size).round(6).tolist()}

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        genes = np.clip(np.asarray(design["genes"]) + rng.normal(0, 0.1, self.size), 0, 1)
        return {"genes": genes.round(6).tolist()}

    def validate(self, design: Design) -> None:
        if len(design.get("genes", [])) != self.size:
            raise InvalidDesign(f"genes: expected {self.size} numbers")

    def complexity(self, design: Design) -> Complexity:
        return Complexity(sum(g > 0.5 for g in design["genes"]), {"genes": self.size})

    def n_params(self, design: Design) -> int:
        return self.size

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        genes = np.asarray(design["genes"])
        fitness = float(genes.sum() - np.square(params - genes).sum())
        return EpisodeResult(fitness, length, length * 2)


@dataclass(frozen=True)
class Outcome:
    fitness: float
    steps: int


def fake_training(task) -> Outcome:
    """Fitness grows with the quantity trained; steps are at most the allowance."""
    rng = np.random.default_rng(task.seed)
    genes = np.asarray(task.design["genes"])
    fitness = float(genes.sum() * (1 - 1 / (1 + task.quantity)) + rng.normal(0, 0.05))
    return Outcome(fitness, task.allowance - int(rng.integers(0, 3)))
