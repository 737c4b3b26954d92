"""Differential evolution over a parametric controller: nevergrad's TwoPointsDE.

The study's gym-rem 3D code trained its sinusoid controllers with this
optimiser (its text says CMA-ES, which :mod:`workers.learners.cmaes` gives).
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

from envs.base import Design, ParametricProblem
from workers.learners.base import BestEpisode, Learner, TrainingOutcome, TrainingProgress


class DifferentialEvolution(Learner):
    name = "de"

    def __init__(self, popsize: int | None = None) -> None:
        if popsize is not None and (isinstance(popsize, bool) or not isinstance(popsize, int) or popsize < 4):
            raise ValueError("learner_params.popsize must be an integer of at least 4")
        self.popsize = popsize

    def allowance(self, problem: ParametricProblem, quantity: int, length: int) -> int:
        return quantity * length

    def train(
        self, problem: ParametricProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        import nevergrad as ng  # slow to import; only workers that train with DE pay for it

        n = problem.n_params(design)
        best = BestEpisode()
        steps = physics = 0
        if n == 0:
            # Nothing to optimise: one episode tells how the passive body fares.
            result = problem.episode(design, np.zeros(0), length, seed)
            best.offer(result, np.zeros(0))
            steps, physics = result.steps, result.physics_steps
        else:
            rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
            parametrization = ng.p.Array(shape=(n,), lower=0.0, upper=1.0)
            parametrization.random_state = np.random.RandomState(int(rng.integers(2**31 - 1)))
            family = ng.optimizers.TwoPointsDE
            if self.popsize is not None:
                family = ng.families.DifferentialEvolution(crossover="twopoints", popsize=self.popsize)
            optimizer = family(parametrization=parametrization, budget=quantity, num_workers=1)
            report_every = optimizer.llambda
            for episode in range(quantity):
                candidate = optimizer.ask()
                # bounded by nevergrad already; the clip only guards against rounding at the edges
                params = np.clip(np.asarray(candidate.value, dtype=float), 0.0, 1.0)
                result = problem.episode(design, params, length, seed + 1 + episode)
                steps += result.steps
                physics += result.physics_steps
                best.offer(result, params)
                optimizer.tell(candidate, -result.fitness)
                if (episode + 1) % report_every == 0 or episode + 1 == quantity:
                    yield TrainingProgress(steps, physics, best.fitness)
        yield TrainingOutcome(
            fitness=best.fitness,
            steps=steps,
            physics_steps=physics,
            controller={"learner": self.name, "params": best.params.tolist()},
            failed=best.failed,
            failure_reason=best.reason,
        )
