"""Other runs' dispatch latency while MCTS runs search beside them: on the coordinator's loop, and in a search host.

A worker that finishes a task waits for the coordinator to hand it the next
one: its result goes back through Ray, the dispatch loop takes it, asks a run
for a task, reserves its steps and sends it. That wait is the dispatch
latency, measured here as each worker's gap between the end of one task and
the start of its next (the trainer actors' own clocks, one machine), for the
tasks of *other* runs: gym-rem-free runs (``benchmarks/null_problem.py``,
``tournament_ga``) that share the coordinator and the workers with MCTS runs
on RoboGrammar. Three conditions, side by side in one run (interleaved
``--repeats`` times, one Ray and one worker pool for all):

- **alone**: the other runs by themselves;
- **MCTS on the loop**: beside ``--mcts-runs`` MCTS runs whose ask/tell runs on
  the coordinator's loop (every search inline, as before search hosts), so a
  result that comes back while MCTS thinks waits for it;
- **MCTS in a search host**: the same MCTS runs, their searches in search hosts
  (``services/experiment/search_hosts.py``, as ``coopt run`` and the service run them).

Every task, the MCTS runs' too, is a real training by the ``Nap`` learner
below (a plug-in named by ``module:Class``): it sleeps ``nap_s`` (1 s, so the
pool queues nothing: every task waits for its dispatch, as RoboGrammar's
14 s tasks do) and scores the design by a digest of it. The coordinator, its
SQLite stores, the schedulers, the searches (the study's MCTS on the real
grammar), the dispatcher, the pool and the Ray actors are the real ones.
Printed: p50 and p99 of the other runs' dispatch latency per condition, their
ratio to alone's, the MCTS designs trained (both after the first ``WARMUP_S``)
and the coordinator process's CPU per task (the MCTS runs' ask/tell included
when it runs on the loop; the hosts' own CPU is not the coordinator's).

    .venv/bin/python benchmarks/dispatch_latency.py [--seconds 60] [--repeats 2] [--workers 16] [--mcts-runs 4]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import ray  # noqa: E402
from pydantic import Field  # noqa: E402

from benchmarks.dispatch_capacity import start_ray  # noqa: E402
from benchmarks.null_problem import NAME as NULL_PROBLEM  # noqa: E402
from coopt.envs.base import Design, Problem  # noqa: E402
from coopt.envs.params import Params  # noqa: E402
from coopt.services.experiment.dispatcher import Dispatcher  # noqa: E402
from coopt.services.experiment.engine import ExperimentEngine  # noqa: E402
from coopt.services.experiment.search_hosts import SearchHosts  # noqa: E402
from coopt.services.experiment.spec import validate  # noqa: E402
from coopt.services.storage.store import ExperimentStore  # noqa: E402
from coopt.workers.learners.base import Learner, TrainingOutcome, TrainingProgress  # noqa: E402
from coopt.workers.pool import WorkerPool  # noqa: E402
from coopt.workers.protocol import Result  # noqa: E402

NAP = "benchmarks.dispatch_latency:Nap"
WARMUP_S = 10.0  # the first seconds of a condition are not measured (a host's interpreter starts then)


class NapParams(Params):
    nap_s: float = Field(1.0, ge=0, description="seconds a training sleeps")


class Nap(Learner):
    """A training that sleeps ``nap_s`` and scores the design by a digest of it, in [0, 4)."""

    name = "nap"
    Params = NapParams
    params: NapParams

    def allowance(self, problem: Problem, quantity: int, length: int) -> int:
        return quantity * length

    def train(
        self, problem: Problem, design: Design, quantity: int, length: int, seed: int
    ) -> Iterator[TrainingProgress | TrainingOutcome]:
        time.sleep(self.params.nap_s)
        digest = hashlib.sha256(json.dumps(design, sort_keys=True).encode()).digest()
        fitness = int.from_bytes(digest[:4], "big") / 2**32 * 4.0
        yield TrainingOutcome(fitness, quantity * length, quantity * length, {})


def specs(other_runs: int, mcts_runs: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The other runs' experiment and the MCTS runs', with budgets they do not reach in a condition."""
    others = {
        "name": "others",
        "problem": NULL_PROBLEM,
        "learner": NAP,
        "total_steps": 10**7,
        "seeds": other_runs,
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "search_params": {"population": 1000},  # no generation's barrier inside a condition: always a task to give
    }
    mcts = {
        "name": "mcts",
        "problem": "robogrammar",
        "learner": NAP,
        "total_steps": 10**9,
        "seeds": mcts_runs,
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "problem_params": {"above_bound": "keep"},  # the paper presets' problem_params
    }
    return others, mcts


class Timed(ExperimentEngine):
    """An engine that notes every result it is handed: the worker that ran it, when it began and ended."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.timeline: list[tuple[str, float, float]] = []

    def on_result(self, result: Result) -> None:
        self.timeline.append((result.worker, result.started_at, result.finished_at))
        super().on_result(result)


@dataclass
class Measured:
    latencies_ms: list[float] = field(default_factory=list)
    mcts_designs: int = 0
    tasks: int = 0  # every result the coordinator took, the MCTS runs' too
    cpu_s: float = 0.0


def gaps_ms(others: list, mcts: list, since: float, until: float) -> list[float]:
    """Each other run's task's wait for its dispatch: its start less the end of the task its worker ran before."""
    tasks = sorted([(w, s, f, True) for w, s, f in others] + [(w, s, f, False) for w, s, f in mcts])
    gaps, last_end = [], {}
    for worker, started, finished, other in tasks:  # by worker, then by start
        if other and worker in last_end and since <= started <= until:
            gaps.append((started - last_end[worker]) * 1e3)
        last_end[worker] = finished
    return gaps


def condition(pool: WorkerPool, where: str | None, seconds: float, args: argparse.Namespace, into: Measured) -> None:
    """Run the other runs (and the MCTS runs, their searches ``where``: "loop", "host") for ``seconds``."""
    others_spec, mcts_spec = specs(args.other_runs, args.mcts_runs)
    with tempfile.TemporaryDirectory(prefix="coopt-latency-") as tmp, SearchHosts() as hosts:
        stores = [ExperimentStore(Path(tmp) / f"{name}.sqlite") for name in ("others", "mcts")]
        engines = [Timed(validate(others_spec), stores[0])]
        if where is not None:
            engines.append(Timed(validate(mcts_spec), stores[1], search_hosts=hosts if where == "host" else None))
        dispatcher = Dispatcher(pool)
        for engine in engines:
            dispatcher.add(engine)
        start, cpu = time.time(), time.process_time()
        dispatcher.run_until_done(should_stop=lambda: time.time() - start > seconds)
        into.cpu_s += time.process_time() - cpu
        for engine in engines:
            dispatcher.remove(engine)
            engine.stop("cancelled")
        while pool.busy:  # the tasks still running end; their results are dropped
            pool.poll(0.2)
        for store in stores:
            store.close()
    mcts = engines[1].timeline if len(engines) > 1 else []
    into.latencies_ms += gaps_ms(engines[0].timeline, mcts, start + WARMUP_S, start + seconds)
    into.mcts_designs += sum(start + WARMUP_S <= finished <= start + seconds for _, _, finished in mcts)
    into.tasks += len(engines[0].timeline) + len(mcts)


CONDITIONS = {"alone": None, "beside MCTS on the loop": "loop", "beside MCTS in a search host": "host"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="each condition's length, per repeat")
    parser.add_argument("--repeats", type=int, default=2, help="the conditions, interleaved, this many times")
    parser.add_argument("--workers", type=int, default=16, help="trainer actors (they sleep: more than the cores)")
    parser.add_argument("--other-runs", type=int, default=4, help="the other runs (tournament_ga, population 1000)")
    parser.add_argument("--mcts-runs", type=int, default=4, help="MCTS runs beside them (one task in flight each)")
    args = parser.parse_args()
    start_ray(args.workers)
    measured = {name: Measured() for name in CONDITIONS}
    try:
        pool = WorkerPool(args.workers)
        try:
            while pool.size < args.workers:  # every actor up before anything is measured
                pool.poll(0.2)
            for _ in range(args.repeats):
                for name, where in CONDITIONS.items():
                    condition(pool, where, args.seconds, args, measured[name])
        finally:
            pool.shutdown()
    finally:
        ray.shutdown()
    alone = measured["alone"].latencies_ms
    print(
        f"dispatch latency of {args.other_runs} other runs' tasks (a worker's wait between two 1 s tasks), "
        f"{args.workers} workers, {args.mcts_runs} MCTS runs beside them, {args.repeats} x {args.seconds:.0f} s each"
    )
    print(
        f"{'condition':<30} {'tasks':>6} {'p50 ms':>7} {'p99 ms':>7} {'p50 / alone':>11} {'p99 / alone':>11} "
        f"{'MCTS designs':>12} {'coordinator CPU per task (ms)':>29}"
    )
    for name, m in measured.items():
        p50, p99 = np.percentile(m.latencies_ms, [50, 99])
        r50, r99 = p50 / np.percentile(alone, 50), p99 / np.percentile(alone, 99)
        print(
            f"{name:<30} {len(m.latencies_ms):>6} {p50:>7.2f} {p99:>7.2f} {r50:>11.2f} {r99:>11.2f} "
            f"{m.mcts_designs:>12} {m.cpu_s / m.tasks * 1e3:>29.2f}"
        )


if __name__ == "__main__":
    main()
