"""CMA-ES over a parametric controller, as in the study's gym-rem 2D setup.

quantity = episodes; length = steps per episode. The mean starts uniform in
[0, 1]^n, sigma0 = 0.33, bounds [0, 1] (pycma). Fitness is the best episode
return seen, and the controller kept is the parameter vector that reached it.
The last generation is cut to fit the episode allowance and then not told to
CMA-ES, since pycma needs whole generations.
"""

from __future__ import annotations

from collections.abc import Iterator

import cma
import numpy as np
from pydantic import Field

from coopt.envs.params import Params
from coopt.workers.learners.base import Episodes, ParametricLearner, TrainingProgress


class CMAESParams(Params):
    """pycma's settings; the defaults are gym-rem 2D's."""

    sigma0: float = Field(
        0.33, gt=0, le=1, description="initial step size, in the [0, 1] box of the controller's numbers"
    )
    popsize: int | None = Field(None, ge=2, description="candidates per generation; null: pycma's 4 + 3 ln(n)")


class CMAES(ParametricLearner):
    name = "cmaes"
    Params = CMAESParams
    params: CMAESParams

    def optimise(
        self, episodes: Episodes, n: int, quantity: int, rng: np.random.Generator
    ) -> Iterator[TrainingProgress]:
        options = {
            "bounds": [0.0, 1.0],
            # pycma treats seed 0 as "seed from the clock"; keep it nonzero.
            "seed": int(rng.integers(1, 2**31 - 1)),
            "verbose": -9,
        }
        if self.params.popsize is not None:
            options["popsize"] = self.params.popsize
        es = cma.CMAEvolutionStrategy(rng.uniform(0.0, 1.0, n), self.params.sigma0, options)
        while episodes.count < quantity:
            candidates = es.ask()
            take = min(len(candidates), quantity - episodes.count)
            fitnesses = [episodes.run(np.asarray(x, dtype=float)) for x in candidates[:take]]
            if take == len(candidates):
                es.tell(candidates, [-f for f in fitnesses])
            yield episodes.progress()
