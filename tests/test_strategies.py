"""Budget strategies and the run scheduler, on a cheap fake problem."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopt.strategies.budget import Strategy
from coopt.strategies.run import RunScheduler
from coopt.strategies.search import make_search
from coopt.strategies.search.tournament_ga import TournamentGA
from coopt.strategies.tasks import Allowance
from tests.fakes import VectorProblem, fake_training

FULL = Allowance(quantity=40, length=100, steps=4000)


def scheduler(name: str, budget: float, total: int, seed: int = 1, population: int = 8) -> RunScheduler:
    strategy = Strategy(name, budget)
    q, n = strategy.reduced(FULL.quantity, FULL.length)
    search = TournamentGA(VectorProblem(), np.random.default_rng(seed), population=population, tournament_size=2)
    return RunScheduler(strategy, search, total, Allowance(q, n, q * n), FULL, seed)


def simulate(s: RunScheduler, workers: int = 1, order_seed: int = 0, train=None):
    """Run a scheduler to completion with ``workers`` tasks in flight, finishing in random order;
    ``train`` (default :func:`fake_training`) turns a task into its result."""
    train = train or fake_training
    rng = np.random.default_rng(order_seed)
    in_flight, committed = [], []
    while not s.done:
        while len(in_flight) < workers and (task := s.next_task()) is not None:
            in_flight.append(task)
        if s.done:
            break
        assert in_flight, "scheduler stalled"
        task = in_flight.pop(int(rng.integers(len(in_flight))))
        committed += s.record(task.key, train(task))
    return committed


def summary(committed):
    return [(c.task.key, c.result.fitness, c.steps_total, c.best_fitness, c.is_new_best) for c in committed]


def test_quarter_budget_evaluates_about_four_times_as_many_designs():
    full = simulate(scheduler("single_phase", 1.0, 200_000))
    quarter = simulate(scheduler("single_phase", 0.25, 200_000))
    assert len(full) == 50 and len(quarter) == 200
    assert all(c.task.quantity == 10 and c.task.allowance == 1000 for c in quarter)


def test_retrain_end_retrains_exactly_the_final_best_at_full_budget():
    s = scheduler("retrain_end", 0.25, 60_000)
    committed = simulate(s, workers=3)
    retrains = [c for c in committed if c.task.phase == "retrain"]
    assert len(retrains) == 1 and committed[-1] is retrains[0]
    searched = [c for c in committed if c.task.phase == "search"]
    best = max(searched, key=lambda c: c.result.fitness)
    assert retrains[0].task.design_id == best.task.design_id
    assert (retrains[0].task.quantity, retrains[0].task.length) == (FULL.quantity, FULL.length)
    assert committed[-1].steps_total == s.steps_used <= 60_000
    # search stopped exactly when one more design plus the final retrain no longer fitted
    assert best.search_steps_total <= 60_000 - FULL.steps
    assert searched[-1].steps_total + 1000 + FULL.steps > 60_000


def test_retrain_every_new_best_retrains_each_new_best_once_right_after_it():
    s = scheduler("retrain_every_new_best", 0.25, 80_000)
    committed = simulate(s, workers=2)
    new_bests = [c.task.design_id for c in committed if c.task.phase == "search" and c.is_new_best]
    retrained = [c.task.design_id for c in committed if c.task.phase == "retrain"]
    assert new_bests and retrained == new_bests
    for i, c in enumerate(committed):
        if c.task.phase == "retrain":
            assert committed[i - 1].task.key == f"search-{c.task.design_id}"
    assert s.steps_used <= 80_000


def test_unused_remainder_is_smaller_than_one_design():
    s = scheduler("single_phase", 1.0, 10_500)
    simulate(s)
    assert 0 <= s.unused_steps < FULL.steps + 3


@settings(max_examples=25, deadline=None)
@given(
    name=st.sampled_from(["single_phase", "retrain_end", "retrain_every_new_best"]),
    budget=st.sampled_from([0.1, 0.25, 0.5, 1.0]),
    total=st.integers(8_000, 60_000),
    workers=st.integers(2, 6),
    order_seed=st.integers(0, 1000),
)
def test_any_number_of_workers_and_finishing_order_gives_the_same_run(name, budget, total, workers, order_seed):
    sequential = simulate(scheduler(name, budget, total))
    parallel_s = scheduler(name, budget, total)
    parallel = simulate(parallel_s, workers=workers, order_seed=order_seed)
    assert summary(parallel) == summary(sequential)
    assert parallel_s.steps_used <= total
    assert parallel and parallel[-1].steps_total == parallel_s.steps_used


def test_budget_per_design_must_leave_something_to_train():
    with pytest.raises(ValueError, match="leaves quantity at 0"):
        Strategy("single_phase", 0.01).reduced(40, 100)
    with pytest.raises(ValueError, match="budget_per_design"):
        Strategy("single_phase", 1.5)
    with pytest.raises(ValueError, match="unknown strategy"):
        Strategy("retrain_sometimes", 0.5)


# -- the tournament GA's loop, as the studies' DEAP code runs it ---------------------------------------


class LabelProblem(VectorProblem):
    """Designs are labels; mutation and crossover record what was done to whom."""

    def __init__(self) -> None:
        super().__init__(size=1)
        self.count = 0

    def sample_design(self, rng):
        self.count += 1
        return {"genes": [self.count]}

    def mutate(self, design, rng):
        return {"genes": design["genes"], "mutated": design.get("mutated", 0) + 1, **_kept(design)}

    def crossover(self, a, b, rng):
        return {"genes": a["genes"], "crossed_with": b["genes"][0]}


def _kept(design):
    return {"crossed_with": design["crossed_with"]} if "crossed_with" in design else {}


def generation(ga: TournamentGA, fitness) -> list:
    batch = ga.ask(0.0)
    ga.tell([fitness(d) for d in batch])
    return batch


def test_tournament_contestants_are_drawn_with_replacement():
    # DEAP's selTournament (used by both studies: REM2D_main.py:395, modular_er/ea/single.py:21)
    # draws each contestant with random.choice, so a size-2 tournament over 2 designs is won
    # by the worse one whenever it is drawn twice: 1 time in 4 (never, without replacement).
    ga = TournamentGA(LabelProblem(), np.random.default_rng(0), population=2, tournament_size=2)
    generation(ga, lambda d: float(d["genes"][0]))  # design 2 is the better one
    wins = [ga._tournament()["genes"][0] for _ in range(4000)]
    assert 0.22 < wins.count(1) / len(wins) < 0.28


def test_every_child_is_mutated_and_pairs_cross_over_as_pairs():
    # varAnd (deap.algorithms, called at modular_er/ea/single.py:101): pairs (0, 1), (2, 3), ... cross
    # with probability cxpb, both children kept; then every child is mutated (mutation_prob 1.0).
    ga = TournamentGA(LabelProblem(), np.random.default_rng(1), population=6, tournament_size=2, crossover_rate=1.0)
    generation(ga, lambda d: 0.0)
    children = ga.ask(0.0)
    assert all(child["mutated"] == 1 for child in children)
    for i in (0, 2, 4):
        a, b = children[i], children[i + 1]
        assert (a["crossed_with"], b["crossed_with"]) == (b["genes"][0], a["genes"][0])


def test_gym_rem_3d_varies_the_random_generation_without_selecting_it():
    # modular_er/ea/single.py:81-119: the random population is evaluated, then varAnd makes one child
    # of every member in turn, and only the offspring are selected (selTournament, line 119).
    ga = TournamentGA(LabelProblem(), np.random.default_rng(2), population=8, tournament_size=4, select_initial=False)
    label = lambda d: float(d["genes"][0])  # noqa: E731 - the higher the label, the fitter
    first = generation(ga, label)
    children = generation(ga, label)
    assert [c["genes"] for c in children] == [d["genes"] for d in first]  # labels 1..8, in order
    grandchildren = ga.ask(0.0)
    assert np.mean([label(c) for c in grandchildren]) > 6  # from here on tournaments select


def test_gym_rem_2d_selects_the_random_generation():
    # REM2D_main.py:424: offspring = select(population) before any mutation, from the first generation.
    ga = TournamentGA(LabelProblem(), np.random.default_rng(3), population=8, tournament_size=4)
    label = lambda d: float(d["genes"][0])  # noqa: E731
    generation(ga, label)
    assert np.mean([label(c) for c in ga.ask(0.0)]) > 6  # the random generation's mean label is 4.5


def test_select_initial_must_be_a_bool():
    with pytest.raises(ValueError, match="^search_params.select_initial: Input should be a valid boolean$"):
        make_search(
            "tournament_ga", LabelProblem(), np.random.default_rng(0), {"population": 4, "select_initial": "no"}
        )
