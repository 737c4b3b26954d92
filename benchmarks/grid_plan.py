"""The study's whole grid on a simulated cluster: makespan, CPU efficiency, coordinator load.

The grid is the eight paper presets (``examples/paper/*.yaml``: four problems,
Experiments 1 and 2, 60 seeds, 8e6 steps per run, 2,400 runs). Each run is
its real :class:`~coopt.strategies.run.RunScheduler`, built from the preset by the
real spec validation, so the dispatch rules are the scheduler's own: a
generation is asked only once the previous one is told (the barrier), a task
is dispatched only when its whole allowance (and the retrain it may trigger)
fits, retrains come in canonical order, ``retrain_end``'s retrain after the
search. Time is simulated: a task holds one CPU for ``allowance / rate`` seconds
(the problem's steps per CPU second, with a lognormal spread per task), and
the one coordinator spends its per-task cost on each task before the task can
start (a queue of one server, so a saturated coordinator delays every task).
Idle CPUs are filled as the dispatcher fills them (:mod:`coopt.services.experiment.fairness`):
the experiment with the fewest tasks in flight first, inside it the run with
the fewest, ties in turn (a run waiting at a barrier is skipped until one of
its results arrives).

What stands in for what:
- the searches: a stand-in that asks batches of the sizes the preset's search
  asks (``tournament_ga``: its population; ``evogym_ga``: the population, then
  the population less its survivors, by its own ``survivors`` rule; ``mcts``:
  one design at a time), since timing depends only on batch sizes;
- fitness: ``normal + 0.3 log(1 + design id)`` per design (a search that
  improves), a retrain its design's plus a little noise, so
  ``retrain_every_new_best`` retrains about as often as a search that keeps
  finding better designs; every task uses its whole allowance (all the
  presets' learners do);
- the coordinator's cost per task: ``--dispatch-ms`` (measured by
  ``benchmarks/dispatch_capacity.py``) plus the search's own ask/tell cost per
  design, measured here on the real search of each problem.

Scale: simulating all 60 seeds is millions of tasks, so each N is simulated
with S of the 60 seeds on N x S / 60 CPUs (S chosen so that this is a whole
number), and the coordinator's cost per task multiplied by 60 / S (the one
coordinator serves all 60 seeds' tasks): runs are independent and the
dispatcher shares CPUs over runs evenly, so the makespan, the efficiency and
the coordinator's load carry over. The output says which S was used.

    .venv/bin/python benchmarks/grid_plan.py [--cpus 64 1152 10000] [--dispatch-ms 1.6] [--spread 0.3]
"""

from __future__ import annotations

import argparse
import heapq
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopt.envs.base import Design  # noqa: E402
from coopt.services.experiment.fairness import fewest_in_flight_first  # noqa: E402
from coopt.strategies.run import RunScheduler  # noqa: E402
from coopt.strategies.search.base import Search  # noqa: E402
from coopt.strategies.search.evogym_ga import survivors  # noqa: E402
from coopt.strategies.tasks import PlannedTask  # noqa: E402

GOAL_HOURS, GOAL_CPUS, GOAL_EFFICIENCY = 8.0, 1152, 0.9


@dataclass(frozen=True)
class Rate:
    """A problem's training speed in its step unit per CPU second, and where it comes from."""

    steps_per_s: float
    source: str


RATES = {
    "rem2d": Rate(6_800, "README cost table: the reproduction's rows (Box2D), 2026-12-16"),
    "rem3d": Rate(3_000, "README cost table: the reproduction's rows (pybullet), 2026-12-16"),
    "evogym": Rate(390, "README cost table: benchmarks/evogym_learner.py (PPO on Walker-v0)"),
    "robogrammar": Rate(
        50_000 / 272, "README cost table: benchmarks/mppi.py, 50k physics steps/s at 272 per study step"
    ),
}


# ------------------------------------------------------------------ the pure simulation


class BatchShape(Search):
    """Asks batches of the sizes a real search asks (see the module docstring); designs are ids."""

    name = "batch_shape"

    def __init__(self, search: str, population: int = 1, high_survival: float = 0.6) -> None:
        self.search, self.population, self.high_survival = search, population, high_survival
        self._asked = 0
        self._started = False

    def ask(self, budget_used: float) -> list[Design]:
        if self.search == "mcts":
            size = 1
        elif self.search == "evogym_ga" and self._started:
            size = self.population - survivors(self.population, budget_used, self.high_survival)
        else:
            size = self.population
        self._started = True
        batch = [{"id": self._asked + i} for i in range(size)]
        self._asked += size
        return batch

    def tell(self, fitnesses: Sequence[float]) -> None:
        pass


class SimScheduler(RunScheduler):
    """The real scheduler, with every task's seed 0: seeds decide nothing about timing, and
    deriving them (numpy's SeedSequence) was a third of the simulation's time."""

    def task_seed(self, phase: str, design_id: int) -> int:
        return 0


@dataclass(frozen=True)
class SimResult:
    """What the scheduler needs of a result."""

    fitness: float
    steps: int


@dataclass
class SimRun:
    """One run to simulate: its scheduler, which experiment it belongs to, its task speed and
    the coordinator's search cost per design for it."""

    experiment: str
    scheduler: RunScheduler
    steps_per_s: float
    search_s: float = 0.0
    finished_at: float = 0.0  # when its last result came back
    in_flight: int = 0
    ready: bool = True  # False while it waits at a barrier for one of its results
    quality: float = 0.0  # its best fitness so far


@dataclass
class SimExperiment:
    """The runs of one preset, as the dispatcher sees an experiment's engine."""

    name: str
    runs: list[SimRun]
    in_flight: int = 0
    turn: int = 0

    def next_task(self) -> tuple[SimRun, PlannedTask] | None:
        self.turn += 1
        for run in fewest_in_flight_first([r for r in self.runs if r.ready], self.turn):
            task = run.scheduler.next_task()
            if task is not None:
                return run, task
            run.ready = False
        return None


@dataclass(frozen=True)
class Outcome:
    makespan_s: float
    task_s: float  # CPU seconds the tasks ran
    coordinator_s: float  # the coordinator's busy seconds
    tasks: int
    cpus: int
    finished: dict[str, float] = field(default_factory=dict)  # experiment -> when its last run finished
    coordinator_by: dict[str, float] = field(default_factory=dict)  # experiment -> coordinator seconds
    tasks_by: dict[str, int] = field(default_factory=dict)  # experiment -> tasks
    searches_by: dict[str, int] = field(default_factory=dict)  # experiment -> search tasks (designs)

    @property
    def efficiency(self) -> float:
        return self.task_s / (self.cpus * self.makespan_s) if self.makespan_s else 1.0

    @property
    def coordinator_load(self) -> float:
        return self.coordinator_s / self.makespan_s if self.makespan_s else 0.0


def simulate(runs: list[SimRun], cpus: int, dispatch_s: float, spread: float, seed: int = 0) -> Outcome:
    """Run every scheduler to its end on ``cpus`` simulated CPUs (see the module docstring).

    A task's duration is ``allowance / steps_per_s`` times a lognormal factor of
    mean 1 and coefficient of variation ``spread``; before it starts the
    coordinator spends ``dispatch_s`` (plus the run's ``search_s`` for a search
    task) on it, one task after the other.
    """
    rng = np.random.default_rng(seed)
    sigma = math.sqrt(math.log(1 + spread**2))
    grouped: dict[str, list[SimRun]] = {}
    for run in runs:
        grouped.setdefault(run.experiment, []).append(run)
    experiments = [SimExperiment(name, members) for name, members in grouped.items()]
    by_name = {e.name: e for e in experiments}
    running: list[tuple[float, int, SimRun, PlannedTask]] = []  # (end, order, run, task)
    free, now, coordinator_free, busy_coordinator, task_s, count, turn = cpus, 0.0, 0.0, 0.0, 0.0, 0, 0
    coordinator_by = dict.fromkeys(grouped, 0.0)
    tasks_by = dict.fromkeys(grouped, 0)
    searches_by = dict.fromkeys(grouped, 0)

    def next_task() -> tuple[SimRun, PlannedTask] | None:
        nonlocal turn
        turn += 1
        for experiment in fewest_in_flight_first(experiments, turn):
            picked = experiment.next_task()
            if picked is not None:
                return picked
        return None

    while True:
        while free:
            picked = next_task()
            if picked is None:
                break
            run, task = picked
            cost = dispatch_s + (run.search_s if task.phase == "search" else 0.0)
            start = max(now, coordinator_free) + cost
            coordinator_free, busy_coordinator = start, busy_coordinator + cost
            coordinator_by[run.experiment] += cost
            tasks_by[run.experiment] += 1
            searches_by[run.experiment] += task.phase == "search"
            duration = task.allowance / run.steps_per_s * (rng.lognormal(-(sigma**2) / 2, sigma) if spread else 1.0)
            heapq.heappush(running, (start + duration, count, run, task))
            run.in_flight += 1
            by_name[run.experiment].in_flight += 1
            free, count, task_s = free - 1, count + 1, task_s + duration
        if not running:
            break
        now, _, run, task = heapq.heappop(running)
        free += 1
        run.in_flight -= 1
        by_name[run.experiment].in_flight -= 1
        base = rng.normal() + 0.3 * math.log1p(task.design_id)
        fitness = base if task.phase == "search" else max(base, run.quality) + 0.05 * rng.normal()
        run.quality = max(run.quality, fitness)
        run.scheduler.record(task.key, SimResult(fitness, task.allowance))
        run.finished_at = now  # its last result is when it finished
        run.ready = True
    unfinished = [r.experiment for r in runs if not r.scheduler.done]
    if unfinished:
        raise RuntimeError(f"simulation stalled with unfinished runs in {sorted(set(unfinished))}")
    finished: dict[str, float] = {}
    for run in runs:
        finished[run.experiment] = max(finished.get(run.experiment, 0.0), run.finished_at)
    return Outcome(now, task_s, busy_coordinator, count, cpus, finished, coordinator_by, tasks_by, searches_by)


# ------------------------------------------------------------------ the grid


def load_presets() -> list:
    from coopt.services.experiment.spec import load_spec_file

    return [load_spec_file(path) for path in sorted((ROOT / "examples" / "paper").glob("*.yaml"))]


def search_shape(experiment) -> BatchShape:
    params = experiment.search_params
    if experiment.search == "tournament_ga":
        return BatchShape("tournament_ga", params["population"])
    if experiment.search == "evogym_ga":
        return BatchShape("evogym_ga", params.get("population", 25), params.get("high_survival", 0.6))
    return BatchShape(experiment.search)


def sim_runs(experiments: list, seeds: int, search_s: dict[str, float], scale: float = 1.0) -> list[SimRun]:
    """The presets' runs of their first ``seeds`` seeds, each with a fresh scheduler
    (the search cost per design multiplied by ``scale``)."""
    runs = []
    for experiment in experiments:
        keep = set(experiment.spec.seed_list[:seeds])
        for config in experiment.runs:
            if config.seed not in keep:
                continue
            scheduler = SimScheduler(
                config.strategy,
                search_shape(experiment),
                experiment.spec.total_steps,
                config.search_allowance,
                config.retrain_allowance,
                config.seed,
                experiment.spec.retrain_seed,
                config.rung_allowances,
                config.resumes,
            )
            problem = experiment.spec.problem
            runs.append(SimRun(experiment.name, scheduler, RATES[problem].steps_per_s, search_s[problem] * scale))
    return runs


def measure_search_cost(experiments: list, designs: dict[str, int]) -> dict[str, float]:
    """The real search's ask/tell seconds per design, on the coordinator, per problem."""
    from coopt.envs.registry import make_problem
    from coopt.strategies.search import make_search

    costs = {}
    for experiment in experiments:
        problem_name = experiment.spec.problem
        if problem_name in costs:
            continue
        problem = make_problem(problem_name, experiment.problem_params)
        search = make_search(experiment.search, problem, np.random.default_rng(0), experiment.search_params)
        rng = np.random.default_rng(1)
        asked, start = 0, time.process_time()
        while asked < designs[problem_name]:
            batch = search.ask(0.0)
            asked += len(batch)
            search.tell(list(rng.normal(size=len(batch))))
        costs[problem_name] = (time.process_time() - start) / asked
    return costs


def seeds_for(cpus: int, at_least: int) -> int:
    """The fewest seeds (>= ``at_least``) for which cpus x seeds / 60 is a whole number."""
    step = 60 // math.gcd(cpus, 60)
    return min(60, step * math.ceil(at_least / step))


def hours(seconds: float) -> str:
    return f"{seconds / 3600:,.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cpus", type=int, nargs="+", default=[64, 1152, 10_000])
    parser.add_argument(
        "--dispatch-ms",
        type=float,
        default=1.6,
        help="coordinator CPU per task (benchmarks/dispatch_capacity.py, 2026-12-18: 1.59 ms, 2 workers)",
    )
    parser.add_argument("--spread", type=float, default=0.3, help="coefficient of variation of task times (assumed)")
    parser.add_argument("--min-seeds", type=int, default=3, help="simulate at least this many of the 60 seeds")
    args = parser.parse_args()
    wall = time.perf_counter()

    experiments = load_presets()
    runs_total = sum(len(e.runs) for e in experiments)
    print(f"grid: {len(experiments)} presets, {runs_total:,} runs, {experiments[0].spec.total_steps:,.0f} steps each")
    print("task speed per problem (steps per CPU second):")
    for name, rate in RATES.items():
        print(f"  {name:<12} {rate.steps_per_s:>8,.0f}  {rate.source}")
    search_s = measure_search_cost(experiments, {"rem2d": 200, "rem3d": 200, "evogym": 50, "robogrammar": 20})
    print(
        f"coordinator per task: {args.dispatch_ms:g} ms dispatch (benchmarks/dispatch_capacity.py) + the search's "
        "ask/tell per design, measured here on the real searches:"
    )
    for name, cost in search_s.items():
        print(f"  {name:<12} {cost * 1e3:>8.2f} ms per design")
    print(f"task times spread: lognormal, coefficient of variation {args.spread:g} (assumed)\n")

    # lower bounds: all the work on every CPU, and the longest run with unlimited CPUs
    bound_runs = sim_runs(experiments, 1, {name: 0.0 for name in search_s})
    free = simulate(bound_runs, cpus=10**9, dispatch_s=0.0, spread=args.spread)
    critical = max(free.finished.values())
    per_seed_work = free.task_s  # one seed of every preset
    work = per_seed_work * 60
    print(
        f"total work: {work / 3600:,.0f} CPU-hours (from one simulated seed x 60); "
        f"longest chain (unlimited CPUs, no coordinator cost): {hours(critical)}"
    )
    problem_of = {e.name: e.spec.problem for e in experiments}
    coordinator_total = 0.0
    for name, at in sorted(free.finished.items(), key=lambda item: -item[1]):
        coordinator = 60 * (
            free.tasks_by[name] * args.dispatch_ms / 1e3 + free.searches_by[name] * search_s[problem_of[name]]
        )
        coordinator_total += coordinator
        print(
            f"  {name:<26} slowest run alone {hours(at):>7}; {free.tasks_by[name] * 60:>9,} tasks, "
            f"coordinator CPU {hours(coordinator):>7}"
        )
    print(f"coordinator CPU for the grid: {hours(coordinator_total)} (one coordinator: the makespan is at least this)")

    print(
        f"\n{'CPUs':>7} {'seeds':>6} {'makespan':>10} {'work/N':>9} {'efficiency':>11} {'coordinator':>12} {'tasks/s':>9}  slowest preset"
    )
    results = {}
    for cpus in args.cpus:
        seeds = seeds_for(cpus, args.min_seeds)
        scaled = cpus * seeds // 60
        scale = 60 / seeds  # the coordinator serves every seed's tasks
        outcome = simulate(
            sim_runs(experiments, seeds, search_s, scale), scaled, args.dispatch_ms / 1e3 * scale, args.spread
        )
        load = outcome.coordinator_load
        rate = outcome.tasks * 60 / seeds / outcome.makespan_s
        slowest = max(outcome.finished, key=outcome.finished.get)
        results[cpus] = (outcome, load)
        print(
            f"{cpus:>7,} {seeds:>6} {hours(outcome.makespan_s):>10} {hours(work / cpus):>9} "
            f"{outcome.efficiency:>11.2f} {load:>9.2f} core {rate:>9,.0f}  {slowest}"
        )
    print(
        "(seeds: simulated with that many of the 60 seeds on CPUs x seeds / 60 CPUs, the coordinator's cost per task"
        " x 60 / seeds; coordinator: its busy time over the makespan, in cores, 1 = saturated)"
    )

    if GOAL_CPUS in results:
        outcome, load = results[GOAL_CPUS]
        met = outcome.makespan_s <= GOAL_HOURS * 3600 and outcome.efficiency >= GOAL_EFFICIENCY and load < 1
        print(
            f"\ngoal: the grid in < {GOAL_HOURS:g} h on {GOAL_CPUS:,} CPUs at >= {GOAL_EFFICIENCY} efficiency: "
            f"{'met' if met else 'not met'} ({hours(outcome.makespan_s)}, {outcome.efficiency:.2f})"
        )
        if not met:
            print("what stands in the way:")
            if work / GOAL_CPUS > GOAL_HOURS * 3600:
                print(
                    f"- the work itself: {work / 3600:,.0f} CPU-hours / {GOAL_CPUS:,} CPUs = {hours(work / GOAL_CPUS)} "
                    f"even at efficiency 1; {math.ceil(work / (GOAL_HOURS * 3600 * GOAL_EFFICIENCY)):,} CPUs at "
                    f"{GOAL_EFFICIENCY}, or faster step loops"
                )
            if coordinator_total > GOAL_HOURS * 3600:
                print(
                    f"- the coordinator's own work: {hours(coordinator_total)} of CPU in one process, mostly the mcts "
                    "search's ask/tell (RoboGrammar's grammar matching, tens of ms per design and growing with the tree) "
                    "and the per-task dispatch; the search off the coordinator (a process or actor per run) or a "
                    "coordinator per preset takes it off the critical path"
                )
            if critical > GOAL_HOURS * 3600:
                slow = [name for name, at in free.finished.items() if at > GOAL_HOURS * 3600]
                print(
                    f"- the longest run: {hours(critical)} with unlimited CPUs ({', '.join(sorted(slow))}): "
                    "its search asks one design at a time (mcts) or its generations wait for their slowest task, "
                    "so more CPUs do not shorten it; only faster tasks (e.g. MPPI threads per task) or a search "
                    "that asks several designs at once do"
                )
            if load >= 0.5:
                shares = sorted(outcome.coordinator_by.items(), key=lambda item: -item[1])
                top = ", ".join(f"{name} {seconds / outcome.coordinator_s:.0%}" for name, seconds in shares[:3])
                seeds = seeds_for(GOAL_CPUS, args.min_seeds)
                free_coordinator = simulate(
                    sim_runs(experiments, seeds, dict.fromkeys(search_s, 0.0)),
                    GOAL_CPUS * seeds // 60,
                    0.0,
                    args.spread,
                )
                print(
                    f"- the coordinator: busy {load:.0%} of the time (one process, one core), so tasks queue for it; "
                    f"{outcome.coordinator_s / 3600:,.1f} h of its CPU for the grid ({top}); "
                    "the searches' ask/tell run on it (mcts: tens of ms per design). With a free coordinator: "
                    f"{hours(free_coordinator.makespan_s)} at efficiency {free_coordinator.efficiency:.2f}"
                )
                if free_coordinator.makespan_s > 1.1 * max(critical, work / GOAL_CPUS):
                    print(
                        "- the dispatcher's fairness: a freed CPU goes to the experiment with the fewest tasks in "
                        "flight, which is often another preset's (one at a generation barrier), so a run that asks "
                        "one task at a time (mcts) can still wait for a CPU; priority to the runs on the longest "
                        f"chain across experiments would approach {hours(max(critical, work / GOAL_CPUS))}"
                    )
            if outcome.efficiency < GOAL_EFFICIENCY:
                print(
                    f"- efficiency {outcome.efficiency:.2f}: CPUs idle while the long runs finish "
                    "(the tail) and at generation barriers"
                )
    print(f"\n(simulated in {time.perf_counter() - wall:.0f} s)")


if __name__ == "__main__":
    main()
