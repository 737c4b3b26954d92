"""The differential-evolution learner: within its allowance, reproducible, improving, selectable."""

from __future__ import annotations

import numpy as np
import pytest

from coopt.workers.actor import Trainer
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import TrainingOutcome, TrainingProgress
from coopt.workers.learners.de import DifferentialEvolution
from coopt.workers.protocol import Result, Task
from tests.fakes import VectorProblem


def train(quantity: int, seed: int, length: int = 10, popsize: int | None = None):
    learner = DifferentialEvolution(popsize=popsize)
    items = list(learner.train(VectorProblem(size=6), {"genes": [0.9] * 6}, quantity, length, seed))
    assert all(isinstance(i, TrainingProgress) for i in items[:-1])
    assert isinstance(items[-1], TrainingOutcome)
    return items


def test_charges_exactly_quantity_episodes_of_length_steps():
    *progress, outcome = train(quantity=70, seed=3)
    assert outcome.steps == 70 * 10 == DifferentialEvolution().allowance(VectorProblem(), 70, 10)
    assert outcome.physics_steps == 2 * outcome.steps
    # once per population of 30, and after the last episode
    assert [p.steps for p in progress] == [300, 600, 700]


def test_same_seed_same_result_and_other_seed_differs():
    assert train(40, seed=7)[-1] == train(40, seed=7)[-1]
    assert train(40, seed=7)[-1].fitness != train(40, seed=8)[-1].fitness


def test_improves_over_its_first_population():
    *progress, outcome = train(quantity=300, seed=1, popsize=10)
    assert outcome.fitness > progress[0].best_fitness + 0.05
    assert len(outcome.controller["params"]) == 6
    assert outcome.controller["learner"] == "de"


def test_popsize_is_checked():
    with pytest.raises(ValueError, match="learner_params.popsize"):
        make_learner("de", {"popsize": 2})
    with pytest.raises(ValueError, match="learner_params"):
        make_learner("de", {"sigma0": 0.3})


def test_trains_a_rem3d_snake_through_the_trainer():
    """Spec name -> learner, rem3d episodes, exact charge, same result twice."""
    snake = {
        "module": "servo",
        "rotation": 0,
        "children": {"front": {"module": "servo", "rotation": 1, "children": {}}},
    }
    task = Task(
        task_id="t",
        run_id="r",
        problem="rem3d",
        problem_params={},
        learner="de",
        learner_params={"popsize": 4},
        phase="search",
        design_id=0,
        design=snake,
        quantity=6,
        length=240,
        allowance=6 * 240,
        seed=11,
    )
    results = [list(Trainer("w").train(task))[-1] for _ in range(2)]
    for result in results:
        assert isinstance(result, Result) and not result.failed
        assert result.steps == result.physics_steps == 6 * 240
        assert len(result.controller["params"]) == 8 and result.fitness > 0.0
    assert results[0].fitness == results[1].fitness
    assert results[0].controller == results[1].controller
    assert np.all(
        (np.asarray(results[0].controller["params"]) >= 0) & (np.asarray(results[0].controller["params"]) <= 1)
    )
