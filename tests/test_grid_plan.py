"""benchmarks/grid_plan.py's simulation on cases small enough to work out by hand."""

from __future__ import annotations

import pytest

from benchmarks.grid_plan import BatchShape, SearchCost, SimRun, seeds_for, simulate
from coopt.strategies.budget import Strategy
from coopt.strategies.run import RunScheduler
from coopt.strategies.tasks import Allowance

ALLOWANCE = Allowance(quantity=1, length=10, steps=10)


def run(search: str, designs: int = 4, population: int = 2, strategy: str = "single_phase") -> SimRun:
    """One run of ``designs`` one-second tasks (10 steps at 10 steps/s)."""
    scheduler = RunScheduler(
        Strategy(strategy, 1.0), BatchShape(search, population), designs * ALLOWANCE.steps, ALLOWANCE, ALLOWANCE, 1
    )
    return SimRun("exp", scheduler, steps_per_s=10.0)


def test_two_generations_of_two_on_two_cpus_take_two_seconds():
    outcome = simulate([run("tournament_ga")], cpus=2, dispatch_s=0.0, spread=0.0)
    assert (outcome.tasks, outcome.makespan_s, outcome.efficiency) == (4, 2.0, 1.0)


def test_one_cpu_runs_the_four_tasks_one_after_the_other():
    outcome = simulate([run("tournament_ga")], cpus=1, dispatch_s=0.0, spread=0.0)
    assert (outcome.makespan_s, outcome.efficiency) == (4.0, 1.0)


def test_the_coordinator_is_one_server_in_front_of_every_task():
    # t=0: A waits 0.5 s for the coordinator (runs 0.5-1.5), B 1.0 s (1.0-2.0); the barrier
    # holds the second generation until 2.0: C runs 2.5-3.5, D 3.0-4.0.
    outcome = simulate([run("tournament_ga")], cpus=2, dispatch_s=0.5, spread=0.0)
    assert outcome.makespan_s == pytest.approx(4.0)
    assert outcome.efficiency == pytest.approx(4.0 / (2 * 4.0))
    assert outcome.coordinator_load == pytest.approx(2.0 / 4.0)


def test_a_search_asking_one_design_at_a_time_leaves_cpus_idle():
    outcome = simulate([run("mcts")], cpus=4, dispatch_s=0.0, spread=0.0)
    assert (outcome.makespan_s, outcome.efficiency) == (4.0, 0.25)


def test_retrain_end_retrains_after_its_search():
    # search: 4 designs of 10 steps less the held-back retrain = 3 designs (2 + 1), then the retrain
    outcome = simulate([run("tournament_ga", strategy="retrain_end")], cpus=2, dispatch_s=0.0, spread=0.0)
    assert (outcome.tasks, outcome.makespan_s) == (4, 3.0)


def test_runs_share_the_cpus():
    outcome = simulate([run("mcts"), run("mcts")], cpus=2, dispatch_s=0.0, spread=0.0)
    assert (outcome.makespan_s, outcome.efficiency, outcome.finished) == (4.0, 1.0, {"exp": 4.0})


def test_seeds_make_a_whole_number_of_cpus():
    assert [seeds_for(cpus, 3) for cpus in (64, 1152, 10_000)] == [15, 5, 3]


def test_a_run_asking_one_design_at_a_time_gets_the_next_free_cpu():
    # a GA of 3.5 s tasks beside an mcts run of 1 s tasks on 2 CPUs: each time the mcts task
    # ends, its run (none in flight) comes before the GA (one in flight), so its three designs
    # take 3 s end to end; round robin handed the CPU at t = 2 to the GA's turn (4.5 s)
    ga = run("tournament_ga", designs=12, population=4)
    ga = SimRun("ga", ga.scheduler, steps_per_s=10.0 / 3.5)
    mcts = SimRun("mcts", run("mcts", designs=3).scheduler, steps_per_s=10.0)
    outcome = simulate([ga, mcts], cpus=2, dispatch_s=0.0, spread=0.0)
    assert outcome.finished["mcts"] == pytest.approx(3.0)


def test_a_search_cost_per_stretch_of_the_run():
    cost = SearchCost((1.0, 2.0, 5.0), (2, 4))  # designs 0-1: 1 s, 2-3: 2 s, later: 5 s
    assert [cost.of(d) for d in range(6)] == [1.0, 1.0, 2.0, 2.0, 5.0, 5.0]
    assert [cost.total(n) for n in (0, 1, 3, 6)] == [0.0, 1.0, 4.0, 16.0]
    assert SearchCost.stretches([0.1, 0.2]).ends == (20,)  # benchmarks/mcts.py's designs 1-20, then later ones
    with pytest.raises(ValueError, match="one cost per stretch"):
        SearchCost.stretches([])


def test_a_search_on_the_coordinator_delays_every_task_and_in_its_run_only_its_own():
    # an mcts run of three 1 s designs whose ask/tell costs 0.5 s each, beside a GA generation of two 1 s tasks
    # on 3 CPUs: on the coordinator, each of mcts's designs holds the queue for 0.5 s before the dispatch of
    # whatever comes next (the GA's two tasks start at 0.5 s); in its run, only mcts's own tasks wait
    def runs():
        mcts = SimRun("mcts", run("mcts", designs=3).scheduler, 10.0, SearchCost((0.5,)))
        return [mcts, SimRun("ga", run("tournament_ga", designs=2, population=2).scheduler, 10.0)]

    queued = simulate(runs(), cpus=3, dispatch_s=0.0, spread=0.0)
    apart = simulate(runs(), cpus=3, dispatch_s=0.0, spread=0.0, search_on_coordinator=False)
    assert queued.finished == pytest.approx({"mcts": 4.5, "ga": 1.5})
    assert apart.finished == pytest.approx({"mcts": 4.5, "ga": 1.0})
    assert (queued.coordinator_s, apart.coordinator_s) == (1.5, 0.0)
