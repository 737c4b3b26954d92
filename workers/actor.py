"""The trainer actor: owns simulator instances of the problems it is asked to train on.

One actor per worker slot, each pinned to one CPU with one BLAS/torch thread
(set through the environment in :mod:`coopt.workers.ray_session`). ``train`` is a Ray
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

A ``train`` call carries a list of tasks, run in order, and the pool keeps a
call queued behind the running one, so an actor goes from one task to the
next without waiting for the coordinator. ``withdraw(task_ids)`` (also on the
control thread) takes back those that have not begun: they are skipped when
their call comes up, and the pool gives them to an actor that ran out of work.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence

import ray

from coopt.envs.base import Problem
from coopt.envs.registry import make_problem
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import TrainingOutcome, TrainingProgress
from coopt.workers.protocol import Progress, Result, Task, stop_predicate

# An actor forwards a task's progress at most this often: it is for watching (the
# dashboard, the event stream), and each message costs the coordinator a Ray get -
# as much as the task itself when tasks are short. Stops do not depend on it.
PROGRESS_INTERVAL_S = 0.1

# Task ids a trainer remembers having begun. The pool only withdraws tasks it has
# queued on this actor and not heard the end of - at most its queue depth, and if
# begun, among the latest begun here - so a short memory answers exactly.
BEGUN_MEMORY = 256


class Trainer:
    """Runs tasks; plain Python so it can be used (and tested) without Ray."""

    def __init__(self, worker: str) -> None:
        self.worker = worker
        self._problems: dict[tuple[str, str], Problem] = {}
        self._stop: set[str] = set()  # tasks asked to stop (from the control thread)
        self._lock = threading.Lock()  # withdraw (control thread) against a task beginning
        self._withdrawn: set[str] = set()
        self._begun: deque[str] = deque(maxlen=BEGUN_MEMORY)

    def stop(self, task_id: str) -> None:
        self._stop.add(task_id)

    def _stopped(self, task_id: str) -> bool:
        return task_id in self._stop

    def withdraw(self, task_ids: Sequence[str]) -> list[str]:
        """Those of ``task_ids`` that have not begun here; they will be skipped, not run."""
        with self._lock:
            taken = [task_id for task_id in task_ids if task_id not in self._begun]
            self._withdrawn.update(taken)
        return taken

    def train_all(self, tasks: Sequence[Task], node_id: str = "") -> Iterator[Progress | Result]:
        """Run ``tasks`` in order, skipping the withdrawn ones."""
        for task in tasks:
            with self._lock:
                if task.task_id in self._withdrawn:
                    self._withdrawn.discard(task.task_id)
                    continue
                self._begun.append(task.task_id)
            yield from self.train(task, node_id)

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
        curve = [] if task.records_curve else None  # the rule's next references need it
        rule = stop_predicate(task)
        if learner.stoppable:
            options["stop"] = lambda p: (
                self._stopped(task.task_id) or (rule is not None and rule(p.steps, p.best_fitness))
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
            self._stop.discard(task.task_id)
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

    def train(self, tasks: list[Task]):
        forwarded = -PROGRESS_INTERVAL_S
        for message in self._trainer.train_all(tasks, self._node_id):
            if isinstance(message, Progress):
                now = time.monotonic()
                if now - forwarded < PROGRESS_INTERVAL_S:
                    continue
                forwarded = now
            yield message

    @ray.method(concurrency_group="control")
    def stop(self, task_id: str) -> None:
        self._trainer.stop(task_id)

    @ray.method(concurrency_group="control")
    def withdraw(self, task_ids: list[str]) -> list[str]:
        return self._trainer.withdraw(task_ids)
