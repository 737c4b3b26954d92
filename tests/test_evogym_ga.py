"""evogym's GA: the budget-driven survivor schedule and its mutation rules (no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from coopt.envs.evogym.problem import EvogymProblem
from coopt.services.experiment.spec import SpecError, validate
from coopt.strategies.search.evogym_ga import EvogymGA, survivors

WALKER = [[0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [2, 1, 1, 1, 2], [4, 0, 0, 0, 4], [4, 0, 0, 0, 4]]


class RecordingProblem(EvogymProblem):
    """The real problem, noting which designs the GA mutates."""

    def __init__(self) -> None:
        super().__init__()
        self.parents: list[dict] = []

    def try_mutate(self, design, rng):
        self.parents.append(design)
        return super().try_mutate(design, rng)


def keys(problem, designs):
    return [problem.design_key(d) for d in designs]


def test_survivors_fall_linearly_from_60_percent_to_the_minimum_of_2():
    assert survivors(25, 0.0) == 15
    assert survivors(25, 0.5) == 8  # ceil(25 x 0.3)
    assert survivors(25, 0.9) == 2  # ceil(1.5) = 2
    assert survivors(25, 0.99) == 2  # ceil(0.15) = 1, raised to 2
    assert survivors(25, 1.0) == survivors(25, 1.7) == 2
    schedule = [survivors(25, u) for u in np.linspace(0, 1, 101)]
    assert schedule == sorted(schedule, reverse=True)
    assert survivors(3, 0.0, high_survival=0.99) == 2  # always room for one child


def test_first_generation_is_the_population_of_unique_valid_designs():
    problem = EvogymProblem()
    batch = EvogymGA(problem, np.random.default_rng(0)).ask(0.0)
    assert len(batch) == 25 and len(set(keys(problem, batch))) == 25
    assert all(problem.is_valid(d) for d in batch)


def test_children_mutate_the_best_survivors_and_survivors_are_not_asked_again():
    problem = RecordingProblem()
    ga = EvogymGA(problem, np.random.default_rng(1))
    first = ga.ask(0.0)
    fitness = list(np.random.default_rng(2).permutation(25).astype(float))
    ga.tell(fitness)
    # The study sets the survivor count at the top of its generation loop, before training the generation
    # (other_repos/evogym/examples/ga/run.py:155-156) and keeps that many after it (run.py:237): generation
    # 0 was asked at 0.0, so 15 survive however much of the budget its training spent.
    children = ga.ask(0.5)  # 15 survive, 10 children
    assert len(children) == 10
    best = {problem.design_key(first[i]) for i in np.argsort(fitness)[::-1][:15]}
    assert problem.parents and set(keys(problem, problem.parents)) <= best
    assert not set(keys(problem, children)) & set(keys(problem, first))
    assert all(problem.is_valid(c) for c in children)

    ga.tell([100.0 + i for i in range(10)])  # the children are now the best
    problem.parents.clear()
    third = ga.ask(0.9)  # the second generation was asked at 0.5: ceil(25 x 0.3) = 8 survive, the 8 best children
    assert len(third) == 17
    assert set(keys(problem, problem.parents)) <= set(keys(problem, children[2:]))


def test_no_body_is_ever_asked_twice_in_a_run():
    problem = EvogymProblem()
    ga = EvogymGA(problem, np.random.default_rng(3), population=6)
    asked = []
    for generation in range(12):
        batch = ga.ask(generation / 12)
        asked += batch
        ga.tell([float(problem.complexity(d).value) for d in batch])
    assert len(set(keys(problem, asked))) == len(asked) > 6 * 3


def test_same_seed_same_designs():
    def run(seed):
        ga = EvogymGA(EvogymProblem(), np.random.default_rng(seed), population=5)
        out = []
        for _ in range(3):
            batch = ga.ask(0.2)
            out += batch
            ga.tell(list(range(len(batch))))
        return out

    assert run(4) == run(4)
    assert run(4) != run(5)


def test_tell_needs_one_fitness_per_design():
    ga = EvogymGA(EvogymProblem(), np.random.default_rng(0), population=5)
    ga.ask(0.0)
    with pytest.raises(ValueError, match="told 4 fitnesses for a batch of 5"):
        ga.tell([0.0] * 4)


def test_initial_designs_seed_the_first_generation():
    problem = EvogymProblem()
    batch = EvogymGA(problem, np.random.default_rng(0), population=5, initial_designs=[{"body": WALKER}]).ask(0.0)
    assert batch[0] == {"body": WALKER} and len(set(keys(problem, batch))) == 5


def test_a_bad_body_in_a_spec_is_refused_at_the_door_naming_it():
    spec = {
        "name": "bad-body",
        "problem": "evogym",
        "total_steps": 10_000_000,
        "seeds": 1,
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "search_params": {"initial_designs": [{"body": WALKER}, {"body": [[3, 0, 0, 0, 3]] + [[0] * 5] * 4}]},
    }
    with pytest.raises(SpecError, match=r"search_params.initial_designs.1: body is not connected"):
        validate(spec)
    spec["search_params"] = {"initial_designs": [{"body": [[1] * 5] * 5}]}
    with pytest.raises(SpecError, match=r"initial_designs.0: body has no actuator"):
        validate(spec)
    spec["search_params"] = {"population": 2}
    with pytest.raises(SpecError, match="search_params.population"):
        validate(spec)
    spec["search_params"] = {}
    experiment = validate(spec)
    assert (experiment.learner, experiment.search, experiment.search_params) == ("ppo", "evogym_ga", {"population": 25})
    # the study's budget per design: 1001 updates x 128 steps + at most 21 evaluations x 500 steps
    assert experiment.runs[0].search_allowance.steps == 1001 * 128 + 21 * 500
