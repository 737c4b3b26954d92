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
  design, measured here on the real search of each problem; MCTS's grows
  through a run (a later design takes more rollouts), so RoboGrammar's is a
  cost per stretch of the run's designs, as ``benchmarks/mcts.py`` prints it
  (``--mcts-ms``: designs 1-20, 21-200, 201-1000, 1001-5000; measured here
  for the first two stretches if not given, the last one given holding for
  every later design);
- where the search runs: on the coordinator (``--search-on coordinator``, as
  today: its ask/tell queues with every dispatch) or in a process of its run
  (``--search-on run``: it delays only its run's next task).

Scale: simulating all 60 seeds is millions of tasks, so each N is simulated
with S of the 60 seeds on N x S / 60 CPUs (S chosen so that this is a whole
number), and the coordinator's cost per task multiplied by 60 / S (the one
coordinator serves all 60 seeds' tasks): runs are independent and the
dispatcher shares CPUs over runs evenly, so the makespan, the efficiency and
the coordinator's load carry over. The output says which S was used.

    .venv/bin/python benchmarks/grid_plan.py [--cpus 64 1152 10000] [--dispatch-ms 0.595] [--spread 0.3]
        [--mcts-ms 1.6 8.4 120 ...] [--search-on coordinator|run]
"""

from __future__ import annotations

import argparse
import bisect
import heapq
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.mcts import STRETCHES, measure  # noqa: E402
from coopt.envs.base import Design  # noqa: E402
from coopt.services.experiment.fairness import fewest_in_flight_first  # noqa: E402
from coopt.strategies.run import RunScheduler  # noqa: E402
from coopt.strategies.search.base import Search  # noqa: E402
from coopt.strategies.search.evogym_ga import survivors  # noqa: E402
from coopt.strategies.tasks import PlannedTask  # noqa: E402

GOAL_HOURS, GOAL_CPUS, GOAL_EFFICIENCY = 12.0, 1152, 0.75  # issue #24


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


@dataclass(frozen=True)
class SearchCost:
    """A search's ask/tell seconds per design, by stretch of the run: design d (0-based) of stretch i
    (``ends[i - 1] <= d < ends[i]``) costs ``seconds[i]``; the last stretch holds for every later design."""

    seconds: tuple[float, ...] = (0.0,)
    ends: tuple[int, ...] = ()  # one fewer than seconds

    def __post_init__(self) -> None:
        if len(self.ends) != len(self.seconds) - 1:
            raise ValueError("SearchCost: one stretch end fewer than stretch costs")

    @classmethod
    def stretches(cls, seconds: Sequence[float]) -> SearchCost:
        """Costs for benchmarks/mcts.py's stretches (designs 1-20, 21-200, ...), as many as given."""
        if not 1 <= len(seconds) <= len(STRETCHES) + 1:
            raise ValueError(f"one cost per stretch, at most {len(STRETCHES) + 1}: designs up to {STRETCHES}")
        return cls(tuple(seconds), STRETCHES[: len(seconds) - 1])

    def of(self, design: int) -> float:
        return self.seconds[bisect.bisect_right(self.ends, design)]

    def total(self, designs: int) -> float:
        """The seconds of designs 0 .. designs - 1."""
        spent, start = 0.0, 0
        for end, seconds in zip((*self.ends, math.inf), self.seconds):
            spent += seconds * max(0, min(end, designs) - start)
            start = end
        return spent

    def scaled(self, factor: float) -> SearchCost:
        return SearchCost(tuple(s * factor for s in self.seconds), self.ends)


FREE = SearchCost()


@dataclass
class SimRun:
    """One run to simulate: its scheduler, which experiment it belongs to, its task speed and
    its search's cost per design."""

    experiment: str
    scheduler: RunScheduler
    steps_per_s: float
    search: SearchCost = FREE
    finished_at: float = 0.0  # when its last result came back
    designs: int = 0  # search designs asked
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


def simulate(
    runs: list[SimRun], cpus: int, dispatch_s: float, spread: float, seed: int = 0, search_on_coordinator: bool = True
) -> Outcome:
    """Run every scheduler to its end on ``cpus`` simulated CPUs (see the module docstring).

    A task's duration is ``allowance / steps_per_s`` times a lognormal factor of
    mean 1 and coefficient of variation ``spread``; before it starts the
    coordinator spends ``dispatch_s`` on it, one task after the other, and a
    search task also waits for its run's ask/tell (``run.search``): on the
    coordinator, in that same queue, or (``search_on_coordinator=False``) in a
    process of its own run, so that it delays that task alone.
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
            search = 0.0
            if task.phase == "search":
                search = run.search.of(task.design_id)
                run.designs = max(run.designs, task.design_id + 1)
            cost = dispatch_s + (search if search_on_coordinator else 0.0)
            start = max(now, coordinator_free) + cost
            coordinator_free, busy_coordinator = start, busy_coordinator + cost
            coordinator_by[run.experiment] += cost
            start += 0.0 if search_on_coordinator else search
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


def sim_runs(experiments: list, seeds: int, search: dict[str, SearchCost], scale: float = 1.0) -> list[SimRun]:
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
            runs.append(SimRun(experiment.name, scheduler, RATES[problem].steps_per_s, search[problem].scaled(scale)))
    return runs


def measure_search_cost(experiments: list, designs: dict[str, int]) -> dict[str, SearchCost]:
    """The real search's ask/tell seconds per design, per problem named in ``designs`` (RoboGrammar's MCTS:
    benchmarks/mcts.py's measurement of its stretches, up to ``designs["robogrammar"]``)."""
    from coopt.envs.registry import make_problem
    from coopt.strategies.search import make_search

    costs = {}
    for experiment in experiments:
        problem_name = experiment.spec.problem
        if problem_name in costs or problem_name not in designs:
            continue
        if experiment.search == "mcts":
            costs[problem_name] = SearchCost.stretches([ms / 1e3 for *_, ms in measure(designs[problem_name])])
            continue
        problem = make_problem(problem_name, experiment.problem_params)
        search = make_search(experiment.search, problem, np.random.default_rng(0), experiment.search_params)
        rng = np.random.default_rng(1)
        asked, start = 0, time.process_time()
        while asked < designs[problem_name]:
            batch = search.ask(0.0)
            asked += len(batch)
            search.tell(list(rng.normal(size=len(batch))))
        costs[problem_name] = SearchCost(((time.process_time() - start) / asked,))
    return costs


def seeds_for(cpus: int, at_least: int) -> int:
    """The fewest seeds (>= ``at_least``) for which cpus x seeds / 60 is a whole number."""
    step = 60 // math.gcd(cpus, 60)
    return min(60, step * math.ceil(at_least / step))


def hours(seconds: float) -> str:
    return f"{seconds / 3600:,.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def describe(cost: SearchCost) -> str:
    """A search cost per design as benchmarks/mcts.py's stretches read."""
    if len(cost.seconds) == 1:
        return f"{cost.seconds[0] * 1e3:.2f} ms per design"
    starts = (0, *cost.ends)
    parts = [
        f"designs {start + 1}-{end}: {seconds * 1e3:.2f}"
        for start, end, seconds in zip(starts, cost.ends, cost.seconds)
    ]
    return ", ".join(parts) + f", after {cost.ends[-1]}: {cost.seconds[-1] * 1e3:.2f} ms per design"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cpus", type=int, nargs="+", default=[64, 1152, 10_000])
    parser.add_argument(
        "--dispatch-ms",
        type=float,
        default=0.595,
        help="coordinator CPU per task (benchmarks/dispatch_capacity.py, 2026-12-20 on a quiet machine: 0.595 ms)",
    )
    parser.add_argument(
        "--mcts-ms",
        type=float,
        nargs="+",
        help="RoboGrammar's MCTS ask/tell per design for benchmarks/mcts.py's stretches (designs 1-20, 21-200, "
        "201-1000, 1001-5000), as it prints them; the last given holds for every later design "
        "(default: measured here, designs 1-20 and 21-200)",
    )
    parser.add_argument(
        "--search-on",
        choices=("coordinator", "run"),
        default="coordinator",
        help="where a search's ask/tell runs: on the coordinator (queued with every dispatch) or in a process of "
        "its run (delaying that run only)",
    )
    parser.add_argument("--spread", type=float, default=0.3, help="coefficient of variation of task times (assumed)")
    parser.add_argument("--min-seeds", type=int, default=3, help="simulate at least this many of the 60 seeds")
    args = parser.parse_args()
    wall = time.perf_counter()
    on_coordinator = args.search_on == "coordinator"

    experiments = load_presets()
    runs_total = sum(len(e.runs) for e in experiments)
    print(f"grid: {len(experiments)} presets, {runs_total:,} runs, {experiments[0].spec.total_steps:,.0f} steps each")
    print("task speed per problem (steps per CPU second):")
    for name, rate in RATES.items():
        print(f"  {name:<12} {rate.steps_per_s:>8,.0f}  {rate.source}")
    designs = {"rem2d": 200, "rem3d": 200, "evogym": 50} | ({} if args.mcts_ms else {"robogrammar": 200})
    search = measure_search_cost(experiments, designs)
    sources = dict.fromkeys(search, "measured here")
    if args.mcts_ms:
        search["robogrammar"] = SearchCost.stretches([ms / 1e3 for ms in args.mcts_ms])
        sources["robogrammar"] = "--mcts-ms, from benchmarks/mcts.py"
    print(
        f"coordinator per task: {args.dispatch_ms:g} ms dispatch (benchmarks/dispatch_capacity.py); the searches' "
        f"ask/tell per design, on the {args.search_on}:"
    )
    for name, cost in search.items():
        print(f"  {name:<12} {describe(cost)} ({sources[name]})")
    print(f"task times spread: lognormal, coefficient of variation {args.spread:g} (assumed)\n")

    # lower bounds: all the work on every CPU, and the longest run with unlimited CPUs
    free_search = dict.fromkeys(search, FREE)
    bound_runs = sim_runs(experiments, 1, free_search)
    free = simulate(bound_runs, cpus=10**9, dispatch_s=0.0, spread=args.spread)
    critical = max(free.finished.values())
    chained = simulate(sim_runs(experiments, 1, search), 10**9, 0.0, args.spread, search_on_coordinator=False)
    critical_searching = max(chained.finished.values())
    work = free.task_s * 60  # one seed of every preset, x 60
    print(
        f"total work: {work / 3600:,.0f} CPU-hours (from one simulated seed x 60); longest chain (unlimited CPUs): "
        f"{hours(critical)} with the searches free, {hours(critical_searching)} with their ask/tell on the chain"
    )
    problem_of = {e.name: e.spec.problem for e in experiments}
    searching = {name: 0.0 for name in problem_of}  # one seed's search seconds per preset
    for run in bound_runs:
        searching[run.experiment] += search[problem_of[run.experiment]].total(run.designs)
    coordinator_total = 0.0
    for name, at in sorted(free.finished.items(), key=lambda item: -item[1]):
        coordinator = 60 * (free.tasks_by[name] * args.dispatch_ms / 1e3 + on_coordinator * searching[name])
        coordinator_total += coordinator
        print(
            f"  {name:<26} slowest run alone {hours(at):>7}; {free.tasks_by[name] * 60:>9,} tasks, "
            f"coordinator CPU {hours(coordinator):>7}, search {hours(60 * searching[name]):>7}"
        )
    print(f"coordinator CPU for the grid: {hours(coordinator_total)} (one coordinator: the makespan is at least this)")

    def grid(cpus: int, costs: dict[str, SearchCost], dispatch_ms: float, searches_on_coordinator: bool) -> Outcome:
        seeds = seeds_for(cpus, args.min_seeds)
        scale = 60 / seeds  # the coordinator serves every seed's tasks
        runs = sim_runs(experiments, seeds, costs, scale if searches_on_coordinator else 1.0)
        return simulate(
            runs,
            cpus * seeds // 60,
            dispatch_ms / 1e3 * scale,
            args.spread,
            search_on_coordinator=searches_on_coordinator,
        )

    print(
        f"\n{'CPUs':>7} {'seeds':>6} {'makespan':>10} {'work/N':>9} {'efficiency':>11} {'coordinator':>12} {'tasks/s':>9}  slowest preset"
    )
    results = {}
    for cpus in args.cpus:
        seeds = seeds_for(cpus, args.min_seeds)
        outcome = results[cpus] = grid(cpus, search, args.dispatch_ms, on_coordinator)
        rate = outcome.tasks * 60 / seeds / outcome.makespan_s
        slowest = max(outcome.finished, key=outcome.finished.get)
        print(
            f"{cpus:>7,} {seeds:>6} {hours(outcome.makespan_s):>10} {hours(work / cpus):>9} "
            f"{outcome.efficiency:>11.2f} {outcome.coordinator_load:>9.2f} core {rate:>9,.0f}  {slowest}"
        )
    print(
        "(seeds: simulated with that many of the 60 seeds on CPUs x seeds / 60 CPUs, the coordinator's cost per task"
        " x 60 / seeds; coordinator: its busy time over the makespan, in cores, 1 = saturated)"
    )
    if GOAL_CPUS in results:
        report_goal(results[GOAL_CPUS], grid, search, args, work, critical, critical_searching)
    print(f"\n(simulated in {time.perf_counter() - wall:.0f} s)")


def report_goal(
    outcome: Outcome,
    grid: Callable[[int, dict[str, SearchCost], float, bool], Outcome],
    search: dict[str, SearchCost],
    args: argparse.Namespace,
    work: float,
    critical: float,
    critical_searching: float,
) -> None:
    """Whether the goal is met on GOAL_CPUS, and if not, the grid again with each cost taken away alone."""
    met = outcome.makespan_s <= GOAL_HOURS * 3600 and outcome.efficiency >= GOAL_EFFICIENCY
    print(
        f"\ngoal: the grid in < {GOAL_HOURS:g} h on {GOAL_CPUS:,} CPUs at >= {GOAL_EFFICIENCY} efficiency, "
        f"with the study's sequential MCTS: {'met' if met else 'not met'} "
        f"({hours(outcome.makespan_s)}, {outcome.efficiency:.2f})"
    )
    if met:
        return
    on_coordinator = args.search_on == "coordinator"
    mcts_free = {name: FREE if name == "robogrammar" else cost for name, cost in search.items()}
    alone = {"MCTS free (its ask/tell costs nothing)": (mcts_free, args.dispatch_ms, on_coordinator)}
    alone["dispatch free (0 ms per task)"] = (search, 0.0, on_coordinator)
    if on_coordinator:
        alone["the searches off the coordinator (a process per run)"] = (search, args.dispatch_ms, False)
    coordinator_free = "the coordinator free (no dispatch, no ask/tell)"
    alone[coordinator_free] = (dict.fromkeys(search, FREE), 0.0, True)
    outcomes = {}
    print(f"what stands in the way, each taken away alone ({GOAL_CPUS:,} CPUs):")
    for label, (costs, dispatch_ms, searches_on_coordinator) in alone.items():
        variant = outcomes[label] = grid(GOAL_CPUS, costs, dispatch_ms, searches_on_coordinator)
        print(
            f"- with {label}: {hours(variant.makespan_s)} at efficiency {variant.efficiency:.2f}, "
            f"coordinator busy {variant.coordinator_load:.0%}"
        )
    bound, unqueued = max(critical, work / GOAL_CPUS), outcomes[coordinator_free].makespan_s
    if unqueued > 1.1 * bound:
        print(
            f"- the dispatcher's fairness: with the coordinator free the grid still takes {hours(unqueued)}, "
            f"not {hours(bound)}: a freed CPU goes to the experiment with the fewest tasks in flight, often another "
            "preset's, so a run that asks one task at a time (mcts) waits for a CPU"
        )
    print(
        f"- the sequential chain of one RoboGrammar run (unlimited CPUs): {hours(critical)} with MCTS free, "
        f"{hours(critical_searching)} with its ask/tell ({describe(search['robogrammar'])}): MCTS asks one "
        "design at a time, each waiting for the last one's result, so only faster tasks (MPPI threads per task) "
        "or a search asking several designs at once shorten it"
    )
    print(
        f"- the work: {work / 3600:,.0f} CPU-hours / {GOAL_CPUS:,} CPUs = {hours(work / GOAL_CPUS)} at efficiency 1, "
        f"{hours(work / GOAL_CPUS / GOAL_EFFICIENCY)} at {GOAL_EFFICIENCY}: under {GOAL_HOURS:g} h needs an efficiency "
        f"of {work / (GOAL_CPUS * GOAL_HOURS * 3600):.2f} or more"
    )
    if critical > GOAL_HOURS * 3600 * 0.9:
        print(
            f"- efficiency: the work keeps {GOAL_EFFICIENCY} of at most {work / (critical * GOAL_EFFICIENCY):,.0f} "
            f"CPUs busy through a {hours(critical)} chain; on more, they idle in the tail while the RoboGrammar "
            "runs finish"
        )


if __name__ == "__main__":
    main()
