"""early_stop: gesp, ctalatii and ctalatii_gesp, the study's own rules, pinned to its index
arithmetic (the stop indices of the study's code, src/NestedOptimization.py next_inner, on
hand-made curves), and deterministic whatever the number of workers."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.spec import SpecError, validate
from coopt.services.storage.store import ExperimentStore
from coopt.strategies.budget import Strategy
from coopt.strategies.early_stop import early_stop_rule
from coopt.strategies.early_stop.study import CtalatiiParams, GESPParams
from coopt.strategies.run import RunScheduler
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.strategies.tasks import Allowance
from coopt.workers.actor import Trainer
from coopt.workers.protocol import IndexStop, Task, stop_predicate
from tests.fakes import VectorProblem
from tests.service_harness import TINY, rows
from tests.test_successive_halving import design_with_params, simulate

# The research's cases run the study's code with max_frames = 100,000: grace below
# int(100000 * 0.001) = 100 steps, cap at int(100000 * 0.05) = 5,000 steps.
GRACE, CAP = 100, 5000
NAN = math.nan


def steps(g: int, c: int, n: int) -> list[int]:
    """The research's schedule(g, c, n) as the steps at each point: points 0..g in the grace,
    point c (when below n) the first at the cap."""
    return [i + 1 if i <= g else 100 + (i - g) if i < c else 5000 + (i - c) for i in range(n)]


def stop_index(rule: IndexStop, values: list[float], at: list[int]) -> int | None:
    """The index of the first point (steps ``at[i]``, best so far ``values[i]``) that stops a
    training carrying ``rule``, through the worker's stop_predicate; None: it ran to its end."""
    task = Task("t", "r", "p", {}, "l", {}, "search", 0, {}, len(values), 1, 10**9, 0, stop_index=rule)
    stop = stop_predicate(task)
    return next((i for i, (s, f) in enumerate(zip(at, values)) if stop(s, f)), None)


def gesp(reference, *, ctalatii: float | None = None) -> IndexStop:
    return IndexStop(GRACE, CAP, gesp=tuple(float(v) for v in reference), ctalatii=ctalatii)


CTALATII = IndexStop(GRACE, CAP, ctalatii=0.5)


def test_the_grace_and_the_cap_are_the_studys_fractions_of_the_runs_total_steps():
    for total, grace, cap in [(100_000, 100, 5000), (8_000_000, 8000, 400_000), (12_008_708, 12008, 600_435)]:
        for name in ("gesp", "ctalatii", "ctalatii_gesp"):
            rule = early_stop_rule(name, 1000, total).reference.stop_index
            assert (rule.grace_steps, rule.cap_steps) == (grace, cap)
    rule = early_stop_rule(
        "ctalatii", 1000, 100_000, CtalatiiParams(grace_ratio=0.01, cap_ratio=1, reference_ratio=0.25)
    )
    assert rule.reference.stop_index == IndexStop(1000, 100_000, gesp=None, ctalatii=0.25)
    assert early_stop_rule("gesp", 1000, 100_000).reference.stop_index == IndexStop(GRACE, CAP, gesp=(), ctalatii=None)
    both = early_stop_rule("ctalatii_gesp", 1000, 100_000).reference.stop_index
    assert both == IndexStop(GRACE, CAP, gesp=(), ctalatii=0.5)


# ---- GESP: stop at i when ref[i - g] > obs[i], g the last grace index ----------------------


@pytest.mark.parametrize(
    "case, reference, values, g, expected",
    [
        # G1b: g=1, so point i is compared with ref[i - 1]: ref[2]=3 > obs[3]=2
        ("G1b", [1, 2, 3, 4, 5, 6, 7, 8], [1, 1, 2, 2, 3, 3, 4, 4], 1, 3),
        # G2: g=0, no shift: ref[3]=4 > 3.5
        ("G2", [1, 2, 3, 4, 5, 6], [1, 2, 3, 3.5, 9, 9], 0, 3),
        # G3: a reference of 5 values: NaN (absent) from ref[5] on, so the fall to 0 is never judged
        ("G3", [5, 6, 7, 8, 9], [4, 4, 4, 9, 9, 9, 0, 0, 0, 0], 2, None),
        # ref[0] is never used: the first tested point (g + 1) is compared with ref[1]
        ("ref0", [1e9, 0, 0, 0], [1, 1, 1, 1], 0, None),
        # equal to the reference is no stop (strict >)
        ("equal", [1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6], 0, None),
        # a NaN in the reference never stops; the next value does
        ("nan", [0, NAN, 5, 5], [1, 1, 1, 1], 0, 2),
        # an empty reference (no training ran unstopped yet) never stops
        ("empty", [], [0, 0, 0, 0, 0], 0, None),
    ],
)
def test_gesp_stops_where_the_studys_code_does(case, reference, values, g, expected):
    assert stop_index(gesp(reference), values, steps(g, 99, len(values))) == expected


def test_a_training_with_no_point_in_the_grace_compares_point_i_with_ref_i_plus_1():
    # The study's code raises AttributeError here (its last grace index is never set); coopt's
    # g = -1: the first tested point is still compared with ref[1], and ref[0] is never used.
    at = [150, 160, 170]
    assert stop_index(gesp([9, 0, 2.5, 0]), [1, 2, 3], at) == 1  # ref[2]=2.5 > obs[1]=2
    assert stop_index(gesp([9, 0, 0, 0]), [1, 2, 3], at) is None  # with ref[i] it would stop at 0


def test_the_grace_index_is_the_last_point_in_the_grace_of_this_training_only():
    # one predicate per training: a later training with no grace point does not reuse g=1 (the
    # study's would, comparing point i with ref[i - 1], and never stop this one)
    rule = gesp([1, 2, 3, 4, 5, 6, 7, 8])
    assert stop_index(rule, [1, 1, 2, 2, 3, 3, 4, 4], steps(1, 99, 8)) == 3
    assert stop_index(rule, [3, 3, 3], [150, 160, 170]) == 2  # g=-1: ref[3]=4 > obs[2]=3


def test_the_cap_stops_and_is_tested_before_the_rules():
    assert stop_index(gesp([]), [10, 20, 30, 40, 50, 60], steps(0, 4, 6)) == 4  # G4a
    # CG3: equal to the reference (no GESP stop) and improving (no CTALATII stop) up to the cap
    assert stop_index(gesp([1, 2, 3, 4, 5, 6], ctalatii=0.5), [1, 2, 3, 4, 5, 6, 7, 8], steps(0, 5, 8)) == 5
    # a point still in the grace is never capped, nor tested
    assert stop_index(IndexStop(10, 5, gesp=(9.0, 9.0, 9.0)), [0, 0, 0], [1, 2, 3]) is None


# ---- CTALATII: p = int((i + 1) * 0.5) - 1, stop when p > 0 and obs[i] == obs[p] -------------


@pytest.mark.parametrize(
    "case, values, g, cap, expected",
    [
        ("C1", [1, 2, 3, 3, 3, 3, 3, 3], 0, 99, 5),  # obs[5] == obs[2]
        ("C2a", [5] * 8, 0, 99, 3),  # the earliest possible stop: p=1 at i=3
        ("C2b", [5] * 8, 4, 99, 5),  # after a grace up to 4: obs[5] == obs[2]
        ("C3", list(range(1, 11)), 0, 7, 7),  # always improving: the cap at 7
        ("C4", [3, 1, 2, 4, 1, 1, 5, 1, 1, 1, 1, 1], 0, 99, None),  # raw values, forced monotone
        ("C4+", [3, 1, 2, 4, 1, 1, 5, 1, 1, 1, 1, 1, 1, 1], 0, 99, 13),  # obs[13] == obs[6]
        # E1: a NaN best is kept NaN, and the point after it starts again from its own value
        ("E1", [5, 6, NAN, 1, 1, 1, 1, 1], 0, 99, 7),  # obs[7] == obs[3] == 1
    ],
)
def test_ctalatii_stops_where_the_studys_code_does(case, values, g, cap, expected):
    assert stop_index(CTALATII, values, steps(g, cap, len(values))) == expected


def test_ctalatii_takes_its_reference_ratio():
    flat = [5] * 12
    assert stop_index(IndexStop(GRACE, CAP, ctalatii=0.25), flat, steps(0, 99, 12)) == 7  # p = int(8 / 4) - 1 = 1
    assert stop_index(IndexStop(GRACE, CAP, ctalatii=1.0), flat, steps(0, 99, 12)) == 1  # p = i


# ---- both: either stops, GESP first ---------------------------------------------------------


@pytest.mark.parametrize(
    "case, values, expected",
    [
        ("CG1", [1, 2, 2.5, 5, 6, 7, 8, 9], 2),  # GESP: ref[2]=3 > 2.5
        ("CG2", [9] * 8, 3),  # above the reference but flat: CTALATII
    ],
)
def test_ctalatii_gesp_stops_where_either_does(case, values, expected):
    assert stop_index(gesp([1, 2, 3, 4, 5, 6], ctalatii=0.5), values, steps(0, 99, len(values))) == expected


# ---- the reference: the best search training of the earlier batches that was not stopped ------


@dataclass(frozen=True)
class Trained:
    fitness: float
    curve: list[tuple[int, float]]
    stopped_early: bool = False
    steps: int = 0


def trained(values, stopped=False, at=None) -> Trained:
    at = at or steps(0, 99, len(values))
    return Trained(max(values), list(zip(at, map(float, values))), stopped)


def test_a_stopped_training_never_becomes_the_gesp_reference():
    rule = early_stop_rule("gesp", 1000, 100_000)
    rule.new_batch()
    rule.observe(trained([10, 20, 30, 40, 50], stopped=True))  # G4a: the cap stopped it
    rule.new_batch()
    assert rule.reference.stop_index.gesp == ()  # G4b: still none, so the next is not stopped
    rule.observe(trained([0] * 6))
    rule.new_batch()
    assert rule.reference.stop_index.gesp == (0.0,) * 6  # the far worse design is the reference

    both = early_stop_rule("ctalatii_gesp", 1000, 100_000)
    both.new_batch()
    both.observe(trained([1, 2, 3, 4, 5, 6]))  # CG0
    both.observe(trained([9, 9, 9, 9], stopped=True))  # CG2: the best, stopped by CTALATII
    both.new_batch()
    assert both.reference.stop_index.gesp == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def test_the_reference_is_the_best_unstopped_curve_forced_monotone_and_changes_only_at_a_new_batch():
    rule = early_stop_rule("gesp", 1000, 100_000)
    rule.new_batch()
    rule.observe(trained([1, 3, 2, 4]))  # a best so far that fell (a failed episode's): kept monotone
    assert rule.reference.stop_index.gesp == ()  # the batch being run keeps its reference
    rule.observe(trained([0, 4]))  # the same fitness: the first stays
    rule.new_batch()
    assert rule.reference.stop_index.gesp == (1.0, 3.0, 3.0, 4.0)
    rule.observe(trained([5, 5]))
    rule.new_batch()
    assert rule.reference.stop_index.gesp == (5.0, 5.0)
    assert early_stop_rule("ctalatii", 1000, 100_000).reference.stop_index.gesp is None  # no GESP test


# ---- the worker -------------------------------------------------------------------------------


def test_the_worker_tests_every_cmaes_episode_and_returns_the_curve_gesp_needs():
    problem = Rem2DProblem()
    charge = problem.episode_charge(60)
    task = Task(
        "t", "r", "rem2d", {}, "cmaes", {"popsize": 4}, "search", 0, design_with_params(problem), 6, 60,
        6 * charge, 3, stop_index=IndexStop(2 * charge + 1, 10**9, gesp=()),
    )  # fmt: skip
    kept = list(Trainer("w").train(task))[-1]
    assert not kept.stopped_early and [s for s, _ in kept.curve] == [k * charge for k in range(1, 7)]
    # a reference above every value: the first point past the grace (the 3rd episode, g=1) stops
    high = dataclasses.replace(task, stop_index=IndexStop(2 * charge + 1, 10**9, gesp=(1e9,) * 6))
    stopped = list(Trainer("w").train(high))[-1]
    assert stopped.stopped_early and stopped.steps == 3 * charge and len(stopped.curve) == 3
    # the cap, at the 4th episode; CTALATII needs no curve, so none is sent
    capped = dataclasses.replace(task, stop_index=IndexStop(0, 4 * charge, ctalatii=0.5))
    result = list(Trainer("w").train(capped))[-1]
    assert result.stopped_early and result.steps == 4 * charge and result.curve is None


# ---- runs: the scheduler with a fake training, and rem2d in-process ---------------------------


def scheduler(early_stop: str, total: int, params=None, seed: int = 1) -> RunScheduler:
    strategy = Strategy("single_phase", 1.0, early_stop=early_stop, early_stop_params=params)
    designs = TournamentGA(VectorProblem(), np.random.default_rng(seed), population=6, tournament_size=2)
    search = Allowance(40, 100, 4000)
    return RunScheduler(strategy, designs, total, search, search, seed)


def unstopped_best_curve(searched, before: int) -> tuple[float, ...]:
    best, curve = -math.inf, ()
    for c in searched:
        if c.task.design_id < before and not c.result.stopped_early and c.result.fitness > best:
            best, curve = c.result.fitness, tuple(np.maximum.accumulate([v for _, v in c.result.curve]))
    return curve


@pytest.mark.parametrize("early_stop", ["gesp", "ctalatii", "ctalatii_gesp"])
def test_a_run_is_the_same_on_any_number_of_workers_and_carries_the_earlier_batches_reference(early_stop):
    # progress every 4 episodes of 100 steps (tests/test_successive_halving.py fake_train); a grace
    # of 480 steps holds the first point
    params = {"grace_ratio": 0.006}
    sequential = simulate(scheduler(early_stop, 80_000, params))
    for workers, order in [(2, 3), (4, 7)]:
        parallel = simulate(scheduler(early_stop, 80_000, params), workers=workers, order_seed=order)
        assert [(c.task, c.result) for c in parallel] == [(c.task, c.result) for c in sequential]
    searched = [c for c in sequential if c.task.phase == "search"]
    assert all(c.task.stop_index.grace_steps == 480 and c.task.stop_index.cap_steps == 4000 for c in searched)
    stopped = [c for c in searched if c.result.stopped_early]
    assert stopped and all(c.result.steps < c.task.allowance for c in stopped)
    assert sequential[-1].steps_total == sum(c.result.steps for c in sequential)
    if early_stop == "ctalatii":
        assert all(c.task.stop_index.gesp is None for c in searched)
        return
    first = searched[:6]
    assert all(c.task.stop_index.gesp == () for c in first)  # the first batch has no reference
    batches = sorted({c.task.stop_index.gesp for c in searched}, key=len)
    assert len(batches) > 1
    for c in searched[6:]:
        start = next(d.task.design_id for d in searched if d.task.stop_index.gesp == c.task.stop_index.gesp)
        assert c.task.stop_index.gesp == unstopped_best_curve(searched, start)


def test_as_the_study_ran_it_a_cap_below_every_allowance_stops_every_training_so_gesp_never_has_a_reference():
    committed = simulate(scheduler("gesp", 80_000, {"cap_ratio": 0.02}), workers=3)  # cap: 1,600 of 4,000 steps
    searched = [c for c in committed if c.task.phase == "search"]
    assert all(c.result.stopped_early and c.result.steps == 1600 for c in searched)
    assert all(c.task.stop_index.gesp == () for c in searched)
    best = max(c.result.fitness for c in searched)
    assert committed[-1].best_fitness == best  # a stopped training's fitness is its design's, and the run's best


def engine_rows(spec: dict, tmp_path, in_flight: int) -> pd.DataFrame:
    """The rows of ``spec`` run in this process, no Ray: ``in_flight`` tasks at a time, their
    results given back last first (as a slower first worker would)."""
    store = ExperimentStore(tmp_path / f"state-{in_flight}.sqlite")
    engine, trainer = ExperimentEngine(validate(spec), store), Trainer("in-process")
    while True:
        tasks = []
        while len(tasks) < in_flight and (task := engine.next_task()) is not None:
            tasks.append(task)
        engine.flush()  # as the dispatcher does: the reservations are durable before the tasks run
        if not tasks:
            break
        for task in reversed(tasks):
            engine.on_result(list(trainer.train(task))[-1])
        engine.flush()
    assert engine.done
    out = tmp_path / f"out-{in_flight}"
    out.mkdir()
    store.export_parquet(out / "evaluations.parquet")
    store.close()
    return rows(out / "evaluations.parquet")


@pytest.mark.parametrize("early_stop", ["gesp", "ctalatii", "ctalatii_gesp"])
def test_each_rule_runs_on_rem2d_the_same_one_task_or_two_at_a_time(early_stop, tmp_path):
    spec = {
        **TINY,
        "name": f"rem2d-{early_stop}",
        "total_steps": 12_000,
        "seeds": [1],
        # a grace of 4 episodes of 51 steps (240 steps), no cap below the allowance (16 episodes)
        "strategies": [
            {
                "name": "single_phase",
                "budget_per_design": 1.0,
                "early_stop": early_stop,
                "early_stop_params": {"grace_ratio": 0.02, "cap_ratio": 1},
            }
        ],
        "problem_params": {"quantity": 16, "length": 50},
        "search_params": {"population": 4},
        "learner_params": {"popsize": 4},
    }
    one, two = engine_rows(spec, tmp_path, 1), engine_rows(spec, tmp_path, 2)
    pd.testing.assert_frame_equal(one, two)
    assert one.stopped_early.any() and (one.steps[one.stopped_early] < 16 * 51).all()
    assert one.fitness.cummax().iloc[-1] == one.best_fitness.iloc[-1]  # stopped ones count in the run's best


# ---- the spec ---------------------------------------------------------------------------------


def test_a_strategys_early_stop_params_are_its_rules_options():
    strategy = Strategy("single_phase", 1.0, early_stop="gesp", early_stop_params={"cap_ratio": 0.5})
    assert strategy.early_stop_params == GESPParams(cap_ratio=0.5)
    experiment = validate(
        {**TINY, "strategies": [{"name": "single_phase", "budget_per_design": 1.0, "early_stop": "ctalatii"}]}
    )
    assert experiment.runs[0].strategy.early_stop_params == CtalatiiParams()  # the study's constants
    assert "early_stop_params" not in validate(TINY).spec_json()  # a spec stored before them is the same spec


@pytest.mark.parametrize(
    "strategy, message",
    [
        ({"early_stop": "esnof"}, "strategies.0.early_stop: unknown early_stop 'esnof'; known: "),
        (
            {"early_stop": "gesp", "early_stop_params": {"grace_ratio": 1.5}},
            "strategies.0.early_stop_params.grace_ratio: Input should be less than or equal to 1",
        ),
        (
            {"early_stop": "ctalatii_gesp", "early_stop_params": {"cap_ratio": 0}},
            "strategies.0.early_stop_params.cap_ratio: Input should be greater than 0",
        ),
        (
            {"early_stop": "ctalatii", "early_stop_params": {"reference_ratio": -0.5}},
            "strategies.0.early_stop_params.reference_ratio: Input should be greater than 0",
        ),
        (
            {"early_stop": "gesp", "early_stop_params": {"reference_ratio": 0.5}},  # ctalatii's, not gesp's
            "strategies.0.early_stop_params.reference_ratio: unknown field",
        ),
        (
            {"early_stop": "gesp", "early_stop_params": {"grace_ratio": "0.1"}},
            "strategies.0.early_stop_params.grace_ratio: Input should be a valid number",
        ),
        (
            {"early_stop": "median", "early_stop_params": {"min_samples": 0}},
            "strategies.0.early_stop_params.min_samples: Input should be greater than or equal to 1",
        ),
        (
            {"early_stop_params": {"grace_ratio": 0.01}},
            "strategies.0.early_stop_params: only with early_stop",
        ),
    ],
)
def test_bad_study_early_stop_input_names_the_field(strategy, message):
    with pytest.raises(SpecError, match="^" + message):
        validate({**TINY, "strategies": [{"name": "single_phase", "budget_per_design": 1.0, **strategy}]})


@pytest.mark.parametrize("early_stop", ["gesp", "ctalatii", "ctalatii_gesp"])
def test_a_learner_that_cannot_stop_is_refused_for_the_studys_rules(early_stop):
    spec = {
        **TINY,
        "problem": "robogrammar",
        "problem_params": {},
        "search_params": {},
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0, "early_stop": early_stop}],
    }
    with pytest.raises(SpecError, match="^strategies.0.early_stop: learner mppi cannot stop a training early"):
        validate(spec)
