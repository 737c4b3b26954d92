"""A problem whose training costs nothing, for measuring the coordinator alone.

``benchmarks/dispatch_capacity.py`` names it as a plug-in, ``NAME`` =
``benchmarks.null_problem:NullProblem`` (its Ray puts the repository on every
actor's path); coopt itself never ships it. A design is
one number in [0, 1]; it has no controller parameters, so the real ``cmaes``
learner runs exactly one episode without building an optimiser, and the
episode returns at once: fitness ``-(x - 0.5)^2``, ``length`` steps. What a
task then costs is the coordinator's and Ray's per-task work, the quantity
the benchmark measures, with the real engine, ledger, scheduler, search
(``tournament_ga``), dispatcher, pool and actors around it.
"""

from __future__ import annotations

import numpy as np

from coopt.envs.base import Complexity, Design, EpisodeResult, InvalidDesign, ParametricProblem

NAME = f"{__name__}:NullProblem"


class NullProblem(ParametricProblem):
    name = "null"
    default_learner = "cmaes"
    default_search = "tournament_ga"
    default_search_params = {"population": 100}
    default_quantity = 1
    default_length = 1
    quantity_unit = "episodes"
    step_unit = "one (free) step"
    failure_fitness = -1.0

    def sample_design(self, rng: np.random.Generator) -> Design:
        return {"x": float(rng.uniform())}

    def mutate(self, design: Design, rng: np.random.Generator) -> Design:
        return {"x": float(np.clip(design["x"] + rng.normal(scale=0.1), 0.0, 1.0))}

    def validate(self, design: Design) -> None:
        if not 0.0 <= design.get("x", -1.0) <= 1.0:
            raise InvalidDesign("x must be in [0, 1]")

    def complexity(self, design: Design) -> Complexity:
        return Complexity(1)

    def n_params(self, design: Design) -> int:
        return 0

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        return EpisodeResult(-((design["x"] - 0.5) ** 2), length, length)
