"""retrain_seed: a retrain replays its design's search training and continues it (the study's),
or trains again from an independent seed (fresh)."""

from __future__ import annotations

import numpy as np
import pytest

from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment.spec import SpecError, validate
from coopt.strategies.budget import Strategy
from coopt.strategies.run import RunScheduler
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.strategies.tasks import Allowance
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import TrainingOutcome
from tests.fakes import VectorProblem
from tests.service_harness import TINY

FULL = Allowance(40, 100, 4000)


def first_retrain(retrain_seed: str):
    """Plan tasks of a retrain_every_new_best run until its first retrain; (search task, retrain task)."""
    strategy = Strategy("retrain_every_new_best", 0.25)
    search = TournamentGA(VectorProblem(), np.random.default_rng(3), population=4, tournament_size=2)
    s = RunScheduler(strategy, search, 100_000, Allowance(10, 100, 1000), FULL, 7, retrain_seed)
    first = s.next_task()
    s.record(first.key, _Charged(1.0, first.allowance))
    retrain = s.next_task()
    assert retrain.phase == "retrain" and retrain.design_id == first.design_id
    return first, retrain


class _Charged:
    def __init__(self, fitness: float, steps: int) -> None:
        self.fitness, self.steps = fitness, steps


def test_search_retrain_seed_is_the_search_trainings_own():
    search, retrain = first_retrain("search")
    assert retrain.seed == search.seed
    assert (retrain.quantity, retrain.length) == (FULL.quantity, FULL.length)


def test_fresh_retrain_seed_is_independent_and_the_search_seeds_do_not_move():
    search, retrain = first_retrain("fresh")
    assert retrain.seed != search.seed
    assert search.seed == first_retrain("search")[0].seed


def test_unknown_retrain_seed_is_refused_naming_the_field():
    with pytest.raises(SpecError, match=r"^retrain_seed: "):
        validate({**TINY, "retrain_seed": "again"})
    assert validate(TINY).spec.retrain_seed == "search"


class RecordingRem2D(Rem2DProblem):
    """The real gym-rem 2D problem, remembering every episode's parameters and fitness."""

    def __init__(self) -> None:
        super().__init__()
        self.episodes: list[tuple[list[float], float]] = []

    def episode(self, design, params, length, seed):
        result = super().episode(design, params, length, seed)
        self.episodes.append((np.asarray(params).round(12).tolist(), result.fitness))
        return result


def train(learner_name: str, design, quantity: int, seed: int) -> tuple[TrainingOutcome, list]:
    problem = RecordingRem2D()
    outcome = list(make_learner(learner_name, {}).train(problem, design, quantity, 60, seed))[-1]
    return outcome, problem.episodes


@pytest.mark.parametrize("learner_name", ["cmaes", "de"])
def test_a_retrain_with_the_search_seed_replays_the_search_training_and_continues_it(learner_name):
    problem = Rem2DProblem()
    rng = np.random.default_rng(11)
    design = next(d for d in (problem.sample_design(rng) for _ in range(50)) if problem.n_params(d) >= 8)
    reduced, reduced_episodes = train(learner_name, design, 16, seed=5)
    full, full_episodes = train(learner_name, design, 64, seed=5)
    assert full_episodes[:16] == reduced_episodes
    assert len(full_episodes) == 64 and full.fitness >= reduced.fitness
    other, other_episodes = train(learner_name, design, 16, seed=6)
    assert other_episodes != reduced_episodes
