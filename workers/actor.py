"""The trainer actor: owns simulator instances of the problems it is asked to train on.

One actor per worker slot, each pinned to one CPU with one BLAS/torch thread
(set through the environment in :mod:`workers.ray_session`). ``train`` is a Ray
streaming generator: it yields :class:`Progress` messages while the learner
runs and one :class:`Result` at the end.

``stop(task_id)`` runs on a thread of its own (the ``control`` concurrency
group), beside a running ``train``: it marks the task, and the training ends
at its next progress point - a stoppable learner with the outcome it reached
(CMA-ES and DE after their current episode, PPO after its next evaluation);
any other (MPPI) at the next progress it yields, as a failed result - and the
Result carries the steps used. A stop that arrives before its task starts still stops it; one for a
task that already ended is harmless: the mark names a task id, which this
actor is never given again (a stopped task is dropped, not re-sent), and a
task clears its own mark when it ends.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator

import ray

from envs.base import Problem
from envs.registry import make_problem
from workers.learners import make_learner
from workers.learners.base import TrainingOutcome, TrainingProgress
from workers.protocol import Progress, Result, Task, stop_predicate


class Trainer:
    """Runs tasks; plain Python so it can be used (and tested) without Ray."""

    def __init__(self, worker: str) -> None:
        self.worker = worker
        self._problems: dict[tuple[str, str], Problem] = {}
        self._stop: str | None = None  # the task asked to stop (set from the control thread)

    def stop(self, task_id: str) -> None:
        self._stop = task_id

    def _stopped(self, task_id: str) -> bool:
        return self._stop == task_id

    def problem(self, name: str, params: dict) -> Problem:
        key = (name, json.dumps(params, sort_keys=True))
        if key not in self._problems:
            self._problems[key] = make_problem(name, params)
        return self._problems[key]

    def train(self, task: Task, node_id: str = "") -> Iterator[Progress | Result]:
        started_at = time.time()  # epoch seconds: comparable across the workers of one machine
        problem = self.problem(task.problem, task.problem_params)
        learner = make_learner(task.learner, task.learner_params)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        last = TrainingProgress(0, 0, problem.failure_fitness)
        options: dict = {}
        if task.resume is not None:
            options["resume"] = task.resume
        curve = [] if task.stop_below is not None else None  # the median rule's next references need it
        rule = stop_predicate(task)
        if learner.stoppable:
            options["stop"] = lambda p: self._stopped(task.task_id) or (
                rule is not None and rule(p.steps, p.best_fitness)
            )
        outcome = None
        training = learner.train(problem, task.design, task.quantity, task.length, task.seed, **options)
        try:
            for item in training:
                if isinstance(item, TrainingProgress):
                    last = item
                    if curve is not None:
                        curve.append((item.steps, float(item.best_fitness)))
                    yield Progress(task.task_id, item.steps, item.physics_steps, item.best_fitness)
                    if not learner.stoppable and self._stopped(task.task_id):
                        training.close()
                        break
                else:
                    outcome = item
        except Exception as err:  # a simulator crash fails the design, not the run
            outcome = self._failed(problem, last, f"{type(err).__name__}: {err}")
        finally:
            if self._stopped(task.task_id):
                self._stop = None
        if outcome is None:  # a learner that cannot stop itself, abandoned at a progress point
            outcome = self._failed(problem, last, "stopped: the coordinator asked this task to stop")
        if outcome.steps > task.allowance:
            raise RuntimeError(f"{task.task_id}: learner used {outcome.steps} > allowance {task.allowance}")
        yield Result(
            task_id=task.task_id,
            fitness=float(outcome.fitness),
            steps=outcome.steps,
            physics_steps=outcome.physics_steps,
            wall_s=time.perf_counter() - wall0,
            cpu_s=time.process_time() - cpu0,
            controller=outcome.controller,
            failed=outcome.failed,
            failure_reason=outcome.failure_reason,
            node_id=node_id,
            worker=self.worker,
            stopped_early=outcome.stopped_early,
            resume=outcome.resume if task.send_resume else None,
            curve=None if curve is None else (outcome.curve if outcome.curve is not None else curve),
            started_at=started_at,
            finished_at=time.time(),
        )

    @staticmethod
    def _failed(problem: Problem, last: TrainingProgress, reason: str) -> TrainingOutcome:
        return TrainingOutcome(
            fitness=problem.failure_fitness,
            steps=last.steps,
            physics_steps=last.physics_steps,
            controller={},
            failed=True,
            failure_reason=reason,
        )


@ray.remote(num_cpus=1, max_restarts=0, concurrency_groups={"control": 1})
class TrainerActor:
    def __init__(self, worker: str) -> None:
        self._trainer = Trainer(worker)
        self._node_id = ray.get_runtime_context().get_node_id()

    def describe(self) -> dict:
        return {"worker": self._trainer.worker, "node_id": self._node_id, "pid": os.getpid()}

    def train(self, task: Task):
        yield from self._trainer.train(task, self._node_id)

    @ray.method(concurrency_group="control")
    def stop(self, task_id: str) -> None:
        self._trainer.stop(task_id)
