"""Drives one experiment's runs: plans tasks, charges the ledger, commits rows.

The engine is the coordinator's bookkeeping for one experiment. It never
simulates; it asks each run's scheduler for tasks, reserves their steps,
takes results back, and writes the committed rows with their settlements.

Resuming is replay: the schedulers are rebuilt from the spec and fed the
results already stored, in the order they ask for them, so they reach the
very state they had; only tasks without a stored result are dispatched
again, with the same ids and seeds.

Commits are grouped: what ``on_result`` and ``next_task`` write (raw results,
the rows they let commit with their settlements, reservations) goes into one
open transaction that :meth:`ExperimentEngine.flush` commits. The dispatcher
flushes after routing a batch of results and before submitting the tasks it
asked for, so every reservation is durable before its task is dispatched; the
listener hears of the rows, new bests and finished runs only after the
commit, so nothing is announced that a crash could take back. (A commit is
most of what storing a row costs: one per batch instead of one per write.)

Given search hosts (the dispatcher's loops: ``coopt run`` and the service),
a run whose search is slow (``Search.slow``: MCTS) asks it in a host process
(:mod:`coopt.services.experiment.search_hosts`), so its thinking delays no
other run; ``searching`` names what the dispatcher then waits on beside the
workers. Without them (drivers that run one task at a time in this process)
every search is asked here. Both ask the same designs.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coopt.envs.registry import make_problem
from coopt.services.experiment.fairness import fewest_in_flight_first
from coopt.services.experiment.search_hosts import RemoteSearch, SearchHosts, SearchSpec
from coopt.services.experiment.spec import Experiment, RunConfig
from coopt.services.storage.store import ExperimentStore
from coopt.strategies.budget import counts_for_quality
from coopt.strategies.run import RunScheduler, derive_seed
from coopt.strategies.search import SEARCHES, make_search
from coopt.strategies.tasks import Committed, PlannedTask
from coopt.workers.protocol import Progress, Result, Task

log = logging.getLogger(__name__)


Listener = Callable[[str, dict[str, Any]], None]


@dataclass
class RunState:
    config: RunConfig
    scheduler: RunScheduler
    committed: int = 0
    designs: int = 0
    best: dict[str, float] = field(default_factory=dict)
    finished: bool = False
    in_flight: int = 0
    apart: RemoteSearch | None = None  # its search, when it runs in a search host


class ExperimentEngine:
    def __init__(
        self,
        experiment: Experiment,
        store: ExperimentStore,
        listener: Listener | None = None,
        search_hosts: SearchHosts | None = None,
    ) -> None:
        self.experiment = experiment
        self.store = store
        self.listener = listener or (lambda kind, data: None)
        self.search_hosts = search_hosts
        spec = experiment.spec
        self.problem = make_problem(spec.problem, experiment.problem_params)
        self.runs: list[RunState] = [self._new_run(config) for config in experiment.runs]
        self._stored = store.results()
        self._logged = store.committed_task_ids()
        self._in_flight: dict[str, tuple[RunState, str]] = {}
        self._thinking: dict[str, RunState] = {}  # runs waiting for their search host's answer, by run id
        self._turn = 0
        self._outbox: list[tuple[str, dict[str, Any]]] = []  # events waiting for their commit
        self._batch: ExitStack | None = None  # the open transaction flush() commits

    def _new_run(self, config: RunConfig) -> RunState:
        self.store.open_run(config.run_id, config.index, self.experiment.spec.total_steps)
        seed, name, params = derive_seed(config.seed, 0), self.experiment.search, self.experiment.search_params
        apart = None
        if self.search_hosts is not None and SEARCHES.load(name).slow:
            spec = SearchSpec(name, params, self.experiment.spec.problem, self.experiment.problem_params, seed)
            apart = self.search_hosts.open(spec, f"{self.experiment.name}/{config.run_id}")
        scheduler = RunScheduler(
            config.strategy,
            apart or make_search(name, self.problem, np.random.default_rng(seed), params),
            self.experiment.spec.total_steps,
            config.search_allowance,
            config.retrain_allowance,
            config.seed,
            self.experiment.spec.retrain_seed,
            config.rung_allowances,
            config.resumes,
        )
        return RunState(config, scheduler, apart=apart)

    @property
    def done(self) -> bool:
        return all(run.finished for run in self.runs)

    @property
    def in_flight(self) -> int:
        return len(self._in_flight)

    @property
    def searching(self) -> list[RemoteSearch]:
        """The searches in hosts whose answer a run waits for (empty when none does)."""
        return [run.apart for run in self._thinking.values() if run.apart is not None]

    def next_task(self) -> Task | None:
        """A task from the run with the fewest tasks in flight that has one, ties in turn.

        Runs that ask alike stay level (round robin), and a run that asks one
        design at a time (mcts) gets a worker as soon as its result is in,
        rather than after every other run's turn: it is the longest chain.
        So when such a run's search begins to think in a host, None comes back
        at once: the dispatcher holds that run a worker before it asks again.
        """
        self._turn += 1
        for run in fewest_in_flight_first(self.runs, self._turn):
            if not run.finished:
                thinking = run.config.run_id in self._thinking
                task = self._next_for(run)
                if task is not None:
                    return task
                if not thinking and run.config.run_id in self._thinking:
                    return None
        return None

    def stop(self, status: str) -> None:
        """Stop for good (cancelled, failed): give back every unsettled reservation and mark
        the unfinished runs, so the ledger again equals the committed rows."""
        self.flush()
        self._in_flight.clear()
        self._thinking.clear()
        self.store.release_unsettled()
        for run in self.runs:
            run.in_flight = 0
            if run.apart is not None:
                run.apart.close()
            if not run.finished:
                self.store.set_run_status(run.config.run_id, status)

    def on_progress(self, progress: Progress) -> None:
        run, _ = self._in_flight[progress.task_id]
        self.listener("progress", {"run_id": run.config.run_id, **progress.__dict__})

    def on_result(self, result: Result) -> None:
        """Store a result and commit the rows it completes (durable at the next flush)."""
        run, key = self._in_flight.pop(result.task_id)
        run.in_flight -= 1
        with self._writing():
            self.store.save_result(run.config.run_id, result)
            self._outbox.append(
                ("result", {"run_id": run.config.run_id, "task_id": result.task_id, "fitness": result.fitness})
            )
            self._accept(run, key, result)

    def flush(self) -> None:
        """Commit what was written since the last flush, then hand its events to the listener."""
        batch, self._batch = self._batch, None
        if batch is not None:
            try:
                batch.close()
            except BaseException:
                self._outbox.clear()
                raise
        outbox, self._outbox = self._outbox, []
        for kind, data in outbox:
            self.listener(kind, data)

    @contextmanager
    def _writing(self) -> Iterator[None]:
        """Write inside the open transaction (begun if none is); an error rolls all of it back."""
        if self._batch is None:
            batch = ExitStack()
            batch.enter_context(self.store.transaction())
            self._batch = batch
        try:
            yield
        except BaseException as error:
            batch, self._batch = self._batch, None
            self._outbox.clear()  # rolled back: none of it happened
            if batch is not None:
                batch.__exit__(type(error), error, error.__traceback__)
            raise

    def _next_for(self, run: RunState) -> Task | None:
        """The run's next task, reserved (durable at the next flush), or None."""
        with self._writing():
            while True:
                planned = run.scheduler.next_task()
                if run.scheduler.waiting_for_search:
                    self._thinking[run.config.run_id] = run
                else:
                    self._thinking.pop(run.config.run_id, None)
                if planned is None:
                    self._finish_if_done(run)
                    return None
                task = self._task(run, planned)
                self.store.reserve(run.config.run_id, task.task_id, task.phase, task.allowance)
                stored = self._stored.pop(task.task_id, None)
                if stored is not None:  # replaying a resumed run
                    self._accept(run, planned.key, stored)
                    continue
                self._in_flight[task.task_id] = (run, planned.key)
                run.in_flight += 1
                self._outbox.append(
                    ("task_started", {"run_id": run.config.run_id, "task_id": task.task_id, "phase": task.phase})
                )
                return task

    def _task_id(self, run: RunState, key: str) -> str:
        return f"{self.experiment.name}/{run.config.run_id}/{key}"

    def _task(self, run: RunState, planned: PlannedTask) -> Task:
        return Task(
            task_id=self._task_id(run, planned.key),
            run_id=run.config.run_id,
            problem=self.experiment.spec.problem,
            problem_params=self.experiment.problem_params,
            learner=self.experiment.learner,
            learner_params=self.experiment.learner_params,
            phase=planned.phase,
            design_id=planned.design_id,
            design=planned.design,
            quantity=planned.quantity,
            length=planned.length,
            allowance=planned.allowance,
            seed=planned.seed,
            resume=planned.resume,
            send_resume=planned.send_resume,
            stop_below=None if planned.stop_below is None else list(planned.stop_below),
            stop_final=planned.stop_final,
            stop_index=planned.stop_index,
        )

    def _accept(self, run: RunState, key: str, result: Result) -> None:
        for committed in run.scheduler.record(key, result):
            row = self._row(run, committed)
            if row["task_id"] not in self._logged:
                self.store.commit_evaluation(run.config.index, run.committed, row)
            run.committed += 1
            run.designs += committed.task.phase == "search"
            if committed.is_new_best and counts_for_quality(committed.task.phase, committed.task.rung_budget):
                run.best[committed.task.phase] = committed.best_fitness
            self._outbox.append(("evaluation", row))
        self._finish_if_done(run)

    def _finish_if_done(self, run: RunState) -> None:
        if run.finished or not run.scheduler.done:
            return
        run.finished = True
        if run.apart is not None:
            run.apart.close()
        self.store.set_run_status(run.config.run_id, "finished")
        self._outbox.append(
            (
                "run_finished",
                {"run_id": run.config.run_id, "unused_steps": run.scheduler.unused_steps, "designs": run.designs},
            )
        )

    def _row(self, run: RunState, c: Committed) -> dict[str, Any]:
        config, task, result = run.config, c.task, c.result
        complexity = self.problem.complexity(task.design)
        return {
            "experiment": self.experiment.name,
            "run_id": config.run_id,
            "problem": self.experiment.spec.problem,
            "learner": self.experiment.learner,
            "strategy": config.strategy.name,
            "budget_per_design": config.strategy.budget_per_design,
            "knob": config.strategy.knob,
            "seed": config.seed,
            "retrain_seed": self.experiment.spec.retrain_seed,
            "total_steps": self.experiment.spec.total_steps,
            "task_id": self._task_id(run, task.key),
            "phase": task.phase,
            "rung": task.rung,
            "rung_budget": task.rung_budget,
            "design_id": task.design_id,
            "design": json.dumps(task.design, sort_keys=True),
            "complexity": complexity.value,
            "complexity_detail": json.dumps(complexity.detail, sort_keys=True),
            "quantity": task.quantity,
            "length": task.length,
            "steps": result.steps,
            "physics_steps": result.physics_steps,
            "search_steps_total": c.search_steps_total,
            "steps_total": c.steps_total,
            "fitness": result.fitness,
            "best_fitness": c.best_fitness,
            "is_new_best": c.is_new_best,
            "controller": json.dumps(result.controller, sort_keys=True),
            "node_id": result.node_id,
            "worker": result.worker,
            "wall_s": result.wall_s,
            "cpu_s": result.cpu_s,
            "started_at": result.started_at,
            "finished_at": result.finished_at,
            "failed": result.failed,
            "stopped_early": result.stopped_early,
        }
