"""Differential evolution over a parametric controller: nevergrad's TwoPointsDE.

The study's gym-rem 3D code trained its sinusoid controllers with this
optimiser (its text says CMA-ES, which :mod:`coopt.workers.learners.cmaes` gives).
quantity = episodes = the optimiser's budget; length = steps per episode.
The parameters are a nevergrad Array bounded to [0, 1] (its default
initialisation, centred in the box); nevergrad minimises, so it is told the
negated fitness (a failed episode's penalty fitness included). Candidates
are asked one at a time (one worker), so every episode is told before the
next is asked and the whole run follows from ``seed``.

Fitness is the best episode seen and the controller kept is the parameter
vector that reached it, as for CMA-ES. Progress is reported once per DE
population (30 candidates by nevergrad's default) and after the last episode.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pydantic import Field

from coopt.envs.params import Params
from coopt.workers.learners.base import Episodes, ParametricLearner, TrainingProgress


class DEParams(Params):
    """nevergrad's settings; the default is the study's TwoPointsDE."""

    popsize: int | None = Field(
        None, ge=4, description="population of a two-points DE; null: nevergrad's TwoPointsDE (the study's)"
    )


class DifferentialEvolution(ParametricLearner):
    name = "de"
    Params = DEParams
    params: DEParams

    def optimise(
        self, episodes: Episodes, n: int, quantity: int, rng: np.random.Generator
    ) -> Iterator[TrainingProgress]:
        import nevergrad as ng  # slow to import; only workers that train with DE pay for it

        parametrization = ng.p.Array(shape=(n,), lower=0.0, upper=1.0)
        parametrization.random_state = np.random.RandomState(int(rng.integers(2**31 - 1)))
        family = ng.optimizers.TwoPointsDE
        if self.params.popsize is not None:
            family = ng.families.DifferentialEvolution(crossover="twopoints", popsize=self.params.popsize)
        optimizer = family(parametrization=parametrization, budget=quantity, num_workers=1)
        report_every = optimizer.llambda
        while episodes.count < quantity:
            candidate = optimizer.ask()
            # bounded by nevergrad already; the clip only guards against rounding at the edges
            params = np.clip(np.asarray(candidate.value, dtype=float), 0.0, 1.0)
            optimizer.tell(candidate, -episodes.run(params))
            if episodes.count % report_every == 0 or episodes.count == quantity:
                yield episodes.progress()
