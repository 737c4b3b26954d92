"""Dispatch capacity: tasks per second one coordinator sustains when tasks cost nothing.

The coordinator is the real one of ``coopt run`` (engine, SQLite store and
ledger, run schedulers, ``tournament_ga`` searches, dispatcher, worker pool)
and the workers are real Ray trainer actors; only the problem is free:
``benchmarks/null_problem.py`` (a plug-in named by ``module:Class``) trains a design in one
one-step episode. So every second the run takes is per-task overhead, and the
benchmark prints:

- tasks/s through the whole dispatch loop (Ray's start-up apart);
- the coordinator's CPU time per task: this process's CPU (its Python thread
  and Ray's driver threads) over the tasks, and the Python thread's alone;
- with ``--profile``, where the Python thread's time goes (cProfile on the
  thread's CPU clock, grouped: SQLite, Ray calls, scheduler and search, rows
  and events, the rest). cProfile slows Python code down, so the profiled run's
  rate is not the headline; its shares are.

Then the two halves of that cost apart, to say where the limit is:

- the coordinator's bookkeeping alone: the same engine, store and searches,
  each task trained at once in this process (its training's time left out), no Ray;
- Ray's round trip alone: ready-made tasks sent to actors ``k`` at a time
  (one actor call carries ``k`` tasks and returns their ``k`` results), for
  k = 1, 8, 32, with this process's CPU per task;

and what one coordinator core could dispatch if each actor call carried k
tasks: 1 / (bookkeeping + round trip at k). (The pool itself sends short tasks
up to 32 per call, :func:`coopt.workers.pool.queue_depth`; its results still come
back one message each.)

Scale check (issue #15): gym-rem 2D at full budget is about 0.3 s per task, so
1,152 CPUs need about 3,800 tasks/s, ten times that at budget 0.1. Target:
>= 2,000 tasks/s. On this 2-core machine the trainer actors, Ray's raylet and
the coordinator share two cores, so the CPU per task is the number that
carries over to a cluster (1 / CPU per task is what one coordinator core can
dispatch when the workers are elsewhere).

    .venv/bin/python benchmarks/dispatch_capacity.py [--tasks 4000] [--runs 4] [--workers 2] [--profile]

The last line is ``tasks/s: N``.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ray  # noqa: E402

from benchmarks.null_problem import NAME  # noqa: E402
from coopt.services.experiment.engine import ExperimentEngine  # noqa: E402
from coopt.services.experiment.runner import drive  # noqa: E402
from coopt.services.experiment.spec import validate  # noqa: E402
from coopt.services.storage.store import ExperimentStore  # noqa: E402
from coopt.workers.actor import Trainer  # noqa: E402
from coopt.workers.protocol import Result, Task  # noqa: E402
from coopt.workers.ray_session import THREAD_ENV  # noqa: E402

TARGET = 2_000
PER_CALL = (1, 8, 32)


def spec(tasks: int, runs: int) -> dict:
    """``runs`` single-phase runs of ``tasks / runs`` one-step designs each (population 100)."""
    return {
        "name": "dispatch-capacity",
        "problem": NAME,
        "total_steps": max(1, tasks // runs),
        "seeds": runs,
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
    }


def start_ray(workers: int) -> None:
    """A local Ray whose workers can import the null problem."""
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    ray.init(
        address="local",
        num_cpus=workers,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={
            "env_vars": {**THREAD_ENV, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])},
        },
    )


# cProfile groups: the first whose marker is in a function's file or name wins
GROUPS = (
    ("SQLite (store, ledger)", ("sqlite3", "services/storage/store.py", "services/storage/ledger.py")),
    ("Ray calls (submit, wait, get)", ("ray", "workers/pool.py")),
    ("scheduler and search", ("strategies/",)),
    ("rows, events, progress", ("services/experiment/engine.py", "services/client/progress.py", "json", "tqdm")),
    ("dispatcher", ("services/experiment/dispatcher.py",)),
)


def grouped(profile: cProfile.Profile) -> list[tuple[str, float]]:
    """The profiled thread's own time per group (tottime, so nothing counts twice)."""
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    totals: dict[str, float] = {}
    for (filename, _, function), (_, _, tottime, _, _) in stats.items():
        where = f"{filename} {function}"
        group = next((g for g, markers in GROUPS if any(m in where for m in markers)), "other Python")
        totals[group] = totals.get(group, 0.0) + tottime
    return sorted(totals.items(), key=lambda item: -item[1])


@ray.remote(num_cpus=1, max_restarts=0)
class BatchTrainer:
    """A trainer actor that takes ``k`` tasks per call (the round-trip measurement's)."""

    def __init__(self) -> None:
        self._trainer = Trainer("batch")

    def train_batch(self, tasks: list[Task]) -> list[Result]:
        return [list(self._trainer.train(task))[-1] for task in tasks]


def bookkeeping(tasks: int, runs: int) -> float:
    """The coordinator's CPU seconds per task without Ray: engine, store, schedulers and
    searches as in ``coopt run``, each task trained at once in this thread (not counted)."""
    experiment = validate(spec(tasks, runs))
    trainer = Trainer("in-process")
    with tempfile.TemporaryDirectory(prefix="coopt-dispatch-") as tmp:
        store = ExperimentStore(Path(tmp) / "state.sqlite")
        engine = ExperimentEngine(experiment, store)
        start, training, count = time.thread_time(), 0.0, 0
        while not engine.done:
            task = engine.next_task()
            engine.flush()  # as the dispatcher does: the reservation is durable before dispatch
            if task is None:  # the last call found every run finished
                break
            before = time.thread_time()
            result = list(trainer.train(task))[-1]
            training += time.thread_time() - before
            engine.on_result(result)
            engine.flush()
            count += 1
        spent = time.thread_time() - start - training
        store.close()
    return spent / count


def round_trip(tasks: int, workers: int, per_call: int) -> tuple[float, float]:
    """(process CPU seconds per task, tasks per second) of sending ready-made tasks to
    ``workers`` actors ``per_call`` at a time, one call in flight per actor."""
    experiment = validate(spec(tasks, 1))
    design = {"x": 0.5}
    made = [
        Task(
            f"t{i}",
            "r",
            NAME,
            experiment.problem_params,
            experiment.learner,
            experiment.learner_params,
            "search",
            i,
            design,
            1,
            1,
            1,
            i,
        )
        for i in range(tasks)
    ]
    actors = [BatchTrainer.remote() for _ in range(workers)]
    ray.get([a.train_batch.remote(made[:1]) for a in actors])  # started and warm
    cpu, wall = time.process_time(), time.perf_counter()
    pending, done, position = {}, 0, 0
    for actor in actors:
        pending[actor.train_batch.remote(made[position : position + per_call])] = actor
        position += per_call
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            actor = pending.pop(ref)
            done += len(ray.get(ref))
            if position < tasks:
                pending[actor.train_batch.remote(made[position : position + per_call])] = actor
                position += per_call
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    for actor in actors:
        ray.kill(actor)
    return cpu / done, done / wall


def measure(tasks: int, runs: int, workers: int, profile: bool) -> None:
    experiment = validate(spec(tasks, runs))
    with tempfile.TemporaryDirectory(prefix="coopt-dispatch-") as tmp:
        store = ExperimentStore(Path(tmp) / "state.sqlite")
        engine = ExperimentEngine(experiment, store)
        profiler = cProfile.Profile(time.thread_time) if profile else None
        thread0 = time.thread_time()
        if profiler:
            profiler.enable()
        done = drive(engine, workers=workers)
        if profiler:
            profiler.disable()
        thread_s = time.thread_time() - thread0
        count = sum(store.evaluation_count(run.run_id) for run in experiment.runs)
        store.close()
    rate = count / done.seconds
    print(f"{count:,} tasks on {len(done.workers)} workers in {done.seconds:.2f} s (dispatch loop)")
    rows = [
        ("tasks/s" + (" (profiled: slower)" if profile else ""), f"{rate:,.0f}", f">= {TARGET:,}"),
        ("coordinator CPU per task, process (ms)", f"{done.cpu_s / count * 1e3:.3f}", f"<= {1e3 / TARGET:.3f}"),
        ("  of which its Python thread (ms)", f"{thread_s / count * 1e3:.3f}", ""),
        ("tasks/s one coordinator core could dispatch (1 / CPU per task)", f"{count / done.cpu_s:,.0f}", ""),
        ("workers' busy fraction (mean)", f"{sum(w.busy_fraction for w in done.workers) / len(done.workers):.3f}", ""),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>10}  {target}")
    if profiler:
        groups = grouped(profiler)
        total = sum(t for _, t in groups)
        print(f"\nwhere the Python thread's time goes (cProfile, {total / count * 1e3:.3f} ms per task profiled)")
        for group, seconds in groups:
            print(f"{group:<{width}}  {seconds / count * 1e3:>7.3f} ms  {seconds / total:>6.1%}")
        print("\ntop functions by own time:")
        pstats.Stats(profiler).sort_stats("tottime").print_stats(12)

    books = bookkeeping(tasks, runs)
    print(f"\n{'coordinator bookkeeping alone, no Ray (ms per task)':<{width}}  {books * 1e3:>10.3f}")
    print(
        f"{'Ray round trip alone, k tasks per actor call':<{width}}  {'CPU ms/task':>10}  {'tasks/s':>8}  "
        f"{'one core could dispatch (tasks/s)':>34}"
    )
    for k in PER_CALL:
        cpu, trip_rate = round_trip(tasks, workers, k)
        print(f"{f'  k = {k}':<{width}}  {cpu * 1e3:>10.3f}  {trip_rate:>8,.0f}  {1 / (books + cpu):>34,.0f}")
    print(f"tasks/s: {rate:.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, default=4000, help="tasks in all (one row each)")
    parser.add_argument("--runs", type=int, default=4, help="runs (seeds) the tasks are spread over")
    parser.add_argument("--workers", type=int, default=2, help="trainer actors")
    parser.add_argument("--profile", action="store_true", help="also profile the coordinator's Python thread")
    args = parser.parse_args()
    start_ray(args.workers)
    try:
        measure(args.tasks, args.runs, args.workers, args.profile)
    finally:
        ray.shutdown()


if __name__ == "__main__":
    main()
