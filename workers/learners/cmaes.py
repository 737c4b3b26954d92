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

from envs.base import Design, ParametricProblem
from workers.learners.base import BestEpisode, Learner, TrainingOutcome, TrainingProgress


class CMAES(Learner):
    name = "cmaes"

    def __init__(self, sigma0: float = 0.33, popsize: int | None = None) -> None:
        if not 0 < sigma0 <= 1:
            raise ValueError("learner_params.sigma0 must be in (0, 1]")
        if popsize is not None and popsize < 2:
            raise ValueError("learner_params.popsize must be at least 2")
        self.sigma0 = sigma0
        self.popsize = popsize

    def allowance(self, problem: ParametricProblem, quantity: int, length: int) -> int:
        return quantity * length

    def train(
        self, problem: ParametricProblem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        seeds = np.random.SeedSequence(seed)
        rng = np.random.default_rng(seeds.spawn(1)[0])
        n = problem.n_params(design)
        best = BestEpisode()
        steps = physics = 0
        if n == 0:
            # Nothing to optimise: one episode tells how the passive body fares.
            result = problem.episode(design, np.zeros(0), length, seed)
            best.offer(result, np.zeros(0))
            steps, physics = result.steps, result.physics_steps
        else:
            options = {
                "bounds": [0.0, 1.0],
                # pycma treats seed 0 as "seed from the clock"; keep it nonzero.
                "seed": int(rng.integers(1, 2**31 - 1)),
                "verbose": -9,
            }
            if self.popsize is not None:
                options["popsize"] = self.popsize
            es = cma.CMAEvolutionStrategy(rng.uniform(0.0, 1.0, n), self.sigma0, options)
            episode = 0
            while episode < quantity:
                candidates = es.ask()
                take = min(len(candidates), quantity - episode)
                fitnesses = []
                for x in candidates[:take]:
                    params = np.asarray(x, dtype=float)
                    result = problem.episode(design, params, length, seed + 1 + episode)
                    episode += 1
                    steps += result.steps
                    physics += result.physics_steps
                    best.offer(result, params)
                    fitnesses.append(result.fitness)
                if take == len(candidates):
                    es.tell(candidates, [-f for f in fitnesses])
                yield TrainingProgress(steps, physics, best.fitness)
        yield TrainingOutcome(
            fitness=best.fitness,
            steps=steps,
            physics_steps=physics,
            controller={"learner": self.name, "params": best.params.tolist()},
            failed=best.failed,
            failure_reason=best.reason,
        )

