"""early_stop: median (the median stopping rule) and curve (learning-curve extrapolation),
deterministic whatever the number of workers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment.spec import SpecError, validate
from coopt.strategies.budget import Strategy
from coopt.strategies.early_stop.median import median_reference
from coopt.strategies.run import RunScheduler
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.strategies.tasks import Allowance
from coopt.workers.actor import Trainer
from coopt.workers.learners import make_learner
from coopt.workers.protocol import Task, below_reference, extrapolated_final, stop_predicate
from tests.fakes import VectorProblem
from tests.service_harness import TINY
from tests.test_successive_halving import design_with_params, simulate, summary

FULL = Allowance(40, 100, 4000)


def test_the_reference_is_the_median_of_best_so_far_curves_at_every_step_count():
    curves = [
        [(100, 1.0), (300, 2.0)],
        [(100, 3.0), (200, 4.0)],  # ended at 200: holds 4.0 after it
        [(200, 0.0), (300, 5.0)],  # no value at 100
        [(100, -1.0)],
    ]
    # at 100: {1, 3, -1}; at 200: {1, 4, 0, -1}; at 300: {2, 4, 5, -1}
    assert median_reference(curves) == ((100, 1.0), (200, 0.5), (300, 3.0))
    assert median_reference(curves[:2]) == ()  # fewer than 3 trainings: no reference yet
    assert median_reference(curves, min_samples=4) == ((200, 0.5), (300, 3.0))


def test_a_training_is_stopped_strictly_below_the_reference_in_force_at_its_step_count():
    reference = [(100, 1.0), (300, 3.0)]
    assert not below_reference(reference, 50, -9.0)  # no reference before its first point
    assert below_reference(reference, 250, 0.9) and not below_reference(reference, 250, 1.0)
    assert below_reference(reference, 300, 2.9) and not below_reference([], 300, -9.0)


def scheduler(
    name: str, total: int, early_stop="median", seed: int = 1, search=Allowance(10, 100, 1000)
) -> RunScheduler:
    strategy = Strategy(name, 0.25, early_stop=early_stop)
    designs = TournamentGA(VectorProblem(), np.random.default_rng(seed), population=6, tournament_size=2)
    return RunScheduler(strategy, designs, total, search, FULL, seed)


def test_the_first_batch_is_never_stopped_and_later_ones_use_the_earlier_batches_curves():
    committed = simulate(scheduler("single_phase", 30_000), workers=3)
    searched = [c for c in committed if c.task.phase == "search"]
    first, later = searched[:6], searched[6:]
    assert all(c.task.stop_below == () for c in first) and not any(c.result.stopped_early for c in first)
    assert later[0].task.stop_below == median_reference([c.result.curve for c in first])
    assert any(c.result.stopped_early for c in later)
    stopped = [c for c in later if c.result.stopped_early]
    assert all(c.result.steps < c.task.allowance for c in stopped)  # only what was used is charged
    assert committed[-1].steps_total == sum(c.result.steps for c in committed)
    more = simulate(scheduler("single_phase", 30_000, early_stop=None), workers=3)
    assert len([c for c in more if c.task.phase == "search"]) < len(searched)  # stopping buys designs


def test_retrains_are_never_stopped():
    committed = simulate(scheduler("retrain_every_new_best", 40_000), workers=2)
    retrains = [c for c in committed if c.task.phase == "retrain"]
    assert retrains and all(c.task.stop_below is None for c in retrains)


def test_a_curve_is_extrapolated_linearly_in_log_steps_over_its_recent_half():
    rising = [(s, 2.0 * np.log(s)) for s in (100, 200, 300, 400)]
    assert extrapolated_final(rising, 1600) == pytest.approx(2.0 * np.log(1600))
    # only the recent half (steps >= 200) sets the slope: the early jump does not
    bent = [(100, -50.0)] + rising[1:]
    assert extrapolated_final(bent, 1600) == pytest.approx(2.0 * np.log(1600))
    assert extrapolated_final([(100, 3.0), (200, 3.0), (400, 3.0)], 1600) == 3.0  # flat stays flat
    assert extrapolated_final(rising[:2], 1600) is None  # too few points
    assert extrapolated_final(rising, 4_000) is not None and extrapolated_final(rising, 4_001) is None  # < 10% seen
    assert extrapolated_final([(100, 1.0), (200, -np.inf), (300, 1.0)], 1000) is None


def test_the_curve_rule_stops_at_the_first_point_whose_extrapolation_ends_below_the_reference():
    task = Task(
        "t", "r", "p", {}, "l", {}, "search", 0, {}, 10, 100, 1600, 0, stop_final=(1600, 2.0 * np.log(1600) + 0.01)
    )
    stop = stop_predicate(task)
    assert [stop(s, 2.0 * np.log(s)) for s in (100, 200, 300)] == [False, False, True]
    assert stop_predicate(Task("t", "r", "p", {}, "l", {}, "search", 0, {}, 10, 100, 1600, 0)) is None


def test_the_curve_rules_reference_is_the_median_final_of_earlier_full_trainings():
    # 40 episodes, progress every 4: enough points for an extrapolation from 1,200 steps on
    committed = simulate(scheduler("single_phase", 80_000, "curve", search=Allowance(40, 100, 4000)), workers=3)
    searched = [c for c in committed if c.task.phase == "search"]
    first, later = searched[:6], searched[6:]
    assert all(c.task.stop_final is None and c.task.stop_below is None for c in first)
    assert not any(c.result.stopped_early for c in first)
    assert later[0].task.stop_final == (4000, float(np.median([c.result.fitness for c in first])))
    stopped = [c for c in later if c.result.stopped_early]
    assert stopped and all(c.result.steps < c.task.allowance for c in stopped)
    # a later batch's reference leaves the stopped trainings out
    batch = next(c for c in later if c.task.stop_final != later[0].task.stop_final)
    before = [c for c in searched if c.task.design_id < batch.task.design_id and not c.result.stopped_early]
    assert batch.task.stop_final[1] == float(np.median([c.result.fitness for c in before]))


@settings(max_examples=20, deadline=None)
@given(
    name=st.sampled_from(["single_phase", "retrain_end", "retrain_every_new_best"]),
    early_stop=st.sampled_from(["median", "curve"]),
    total=st.integers(8_000, 40_000),
    workers=st.integers(2, 6),
    order_seed=st.integers(0, 1000),
)
def test_any_number_of_workers_and_finishing_order_gives_the_same_run(name, early_stop, total, workers, order_seed):
    if early_stop == "curve":  # long enough search trainings for curves to be extrapolated
        total, search = total * 4, Allowance(40, 100, 4000)
    else:
        search = Allowance(10, 100, 1000)
    sequential = simulate(scheduler(name, total, early_stop, search=search))
    parallel_s = scheduler(name, total, early_stop, search=search)
    parallel = simulate(parallel_s, workers=workers, order_seed=order_seed)
    assert summary(parallel) == summary(sequential)
    assert parallel_s.steps_used <= total


def test_cmaes_stops_after_the_first_episode_the_predicate_names_even_inside_a_generation():
    problem = Rem2DProblem()
    design = design_with_params(problem)
    learner = make_learner("cmaes", {"popsize": 4})
    seen = []
    items = list(learner.train(problem, design, 20, 60, 3, stop=lambda p: seen.append(p) or len(seen) == 6))
    outcome, charge = items[-1], problem.episode_charge(60)
    assert outcome.stopped_early and [p.steps for p in items[:-1]] == [4 * charge, 6 * charge]
    assert outcome.steps == 6 * charge and len(outcome.resume["fitnesses"]) == 6
    assert [t for t, _ in outcome.curve] == [k * charge for k in range(1, 7)]
    whole = list(learner.train(problem, design, 20, 60, 3, stop=lambda p: False))[-1]
    assert not whole.stopped_early and whole.steps == learner.allowance(problem, 20, 60)
    assert whole.resume["fitnesses"][:6] == outcome.resume["fitnesses"]  # the same training, cut


def test_the_worker_stops_a_cmaes_training_whose_curve_cannot_reach_the_reference():
    problem = Rem2DProblem()
    design = design_with_params(problem)
    charge = problem.episode_charge(60)
    allowance = 20 * charge
    task = Task(
        "t",
        "r",
        "rem2d",
        {},
        "cmaes",
        {"popsize": 4},
        "search",
        0,
        design,
        20,
        60,
        allowance,
        3,
        stop_final=(allowance, 1e9),
    )
    result = list(Trainer("w").train(task))[-1]
    # the first point the rule can judge: 3 episodes, at least 10% of the allowance
    assert result.stopped_early and result.steps == 3 * charge and result.curve is None
    kept = list(Trainer("w").train(dataclasses.replace(task, stop_final=(allowance, -1e9))))[-1]
    assert not kept.stopped_early and kept.steps == allowance


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"strategies": [{"name": "retrain_end", "budget_per_design": 0.5, "early_stop": "mean"}]},
            "strategies.0.early_stop",
        ),
        (
            {
                "problem": "robogrammar",
                "problem_params": {},
                "search_params": {},
                "strategies": [{"name": "single_phase", "budget_per_design": 1.0, "early_stop": "median"}],
            },
            "strategies.0.early_stop: learner mppi cannot stop a training early",
        ),
    ],
)
def test_bad_early_stop_names_the_field(changes, message):
    with pytest.raises(SpecError, match="^" + message):
        validate({**TINY, **changes})
