"""The CMA-ES learner on the fake problem: within its allowance, reproducible, improving."""

from __future__ import annotations

from coopt.workers.learners.base import TrainingOutcome, TrainingProgress
from coopt.workers.learners.cmaes import CMAES
from tests.fakes import VectorProblem


def train(quantity: int, seed: int, length: int = 10):
    items = list(CMAES().train(VectorProblem(size=6), {"genes": [0.9] * 6}, quantity, length, seed))
    assert all(isinstance(i, TrainingProgress) for i in items[:-1])
    assert isinstance(items[-1], TrainingOutcome)
    return items


def test_charges_exactly_quantity_episodes_of_length_steps():
    *progress, outcome = train(quantity=50, seed=3)
    assert outcome.steps == 50 * 10 == CMAES().allowance(VectorProblem(), 50, 10)
    assert outcome.physics_steps == 2 * outcome.steps
    assert [p.steps for p in progress] == sorted(p.steps for p in progress)


def test_same_seed_same_result_and_other_seed_differs():
    assert train(30, seed=7)[-1] == train(30, seed=7)[-1]
    assert train(30, seed=7)[-1].fitness != train(30, seed=8)[-1].fitness


def test_improves_over_its_first_generation():
    *progress, outcome = train(quantity=200, seed=1)
    assert outcome.fitness > progress[0].best_fitness + 0.05
    assert len(outcome.controller["params"]) == 6


def test_improves_a_small_rem2d_design_over_its_first_generation():
    from coopt.envs.rem2d import Rem2DProblem

    problem = Rem2DProblem()
    genes = {"angle": 1.5708, "amplitude": 0.5, "phase": 0.0, "frequency": 0.05, "offset": 0.0}
    design = {
        "shape": "rectangle",
        "width": 0.8,
        "height": 0.5,
        **genes,
        "children": {
            "left": {"shape": "rectangle", "width": 0.6, "height": 0.5, **genes, "children": {}},
            "right": {"shape": "circle", "radius": 0.3, **genes, "children": {}},
        },
    }
    *progress, outcome = CMAES().train(problem, design, 48, 150, seed=5)
    # the study's accounting: length + 1 steps per whole episode (an early end charges fewer)
    assert outcome.steps <= 48 * 151 == CMAES().allowance(problem, 48, 150) and not outcome.failed
    assert outcome.fitness > progress[0].best_fitness
