"""Keeps every worker busy with tasks from every experiment, fairly.

Free worker slots go to the experiment with the fewest tasks in flight (and,
inside each, to its run with the fewest), ties in turn
(:mod:`coopt.services.experiment.fairness`), so no experiment starves another; messages coming
back are routed to the engine that owns the task. The engines' writes are
committed once per round (``engine.flush``): the results of one poll together,
the reservations of one fill together and before any of those tasks is submitted.

A run whose slow search thinks in a search host
(:mod:`coopt.services.experiment.search_hosts`) has nothing to dispatch until
it answers; meanwhile ``route`` looks at the hosts' pipes as well as the
workers (``SEARCH_SLICE_S``), so the answer is taken up within milliseconds
and no other run's results waited for the search. A worker slot is held for
each such run (``fill``), so the task its answer brings goes out at once, as
it did when the search was asked on the loop, instead of waiting for a worker
that another run's task took meanwhile (it is a chain: MCTS asks one design
at a time).

An engine that raises (or stalls: nothing in flight, no search thinking,
nothing to dispatch, not done) is taken out, and ``on_failure`` decides what that means: by
default the error propagates, which is what ``coopt run`` wants; the service
marks that one experiment failed and keeps serving the others.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from multiprocessing.connection import wait
from typing import TypeVar

from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.fairness import fewest_in_flight_first
from coopt.workers.pool import WorkerPool
from coopt.workers.protocol import Progress, Result, Task

T = TypeVar("T")
FailureHandler = Callable[[ExperimentEngine, Exception], None]

# While a search host thinks, the wait for the workers' messages is cut into slices this long and the
# hosts' pipes looked at between two: a worker's message is taken at once, a host's answer within a
# slice (a millisecond on a task of seconds), and each slice costs one Ray wait (about 0.1 ms of CPU).
SEARCH_SLICE_S = 0.002


class SchedulerStalled(RuntimeError):
    """An unfinished experiment with no task in flight and none to dispatch."""


def _raise(engine: ExperimentEngine, error: Exception) -> None:
    raise error


class Dispatcher:
    def __init__(self, pool: WorkerPool, on_failure: FailureHandler = _raise) -> None:
        self.pool = pool
        self.engines: list[ExperimentEngine] = []
        self.on_failure = on_failure
        self._owner: dict[str, ExperimentEngine] = {}
        self._turn = 0

    def add(self, engine: ExperimentEngine) -> None:
        self.engines.append(engine)

    def remove(self, engine: ExperimentEngine) -> None:
        """Stop dispatching for ``engine``: its tasks still running are asked to stop (their
        workers come free at the next progress point) and their results are dropped."""
        if engine in self.engines:
            self.engines.remove(engine)
        for task_id in [t for t, e in self._owner.items() if e is engine]:
            del self._owner[task_id]
            self.pool.stop(task_id)

    def fill(self) -> None:
        """Hand tasks to the workers' queues until they are full or nobody has work. The tasks'
        reservations are committed together (``flush``) before any of them is submitted. When
        nobody has work, a worker left with nothing takes a task queued behind a busy one."""
        asked: list[tuple[ExperimentEngine, Task]] = []
        idle = self.pool.idle
        while len(asked) < idle - self._held() and self.engines:
            self._turn += 1
            held = self._held()
            for engine in fewest_in_flight_first(self.engines, self._turn):
                task = self._guarded(engine, self._next_task, engine)
                if task is not None:
                    asked.append((engine, task))
                    break
                if self._held() > held:  # a search began to think: its run's worker is held, count again
                    break
            else:
                break
        self._flush()
        tasks = []
        for engine, task in asked:
            if engine in self.engines:  # not taken out by a failed flush
                self._owner[task.task_id] = engine
                tasks.append(task)
        if tasks:
            self.pool.submit(tasks)
        if len(asked) < idle - self._held():
            self.pool.balance()

    def route(self, timeout: float = 0.2) -> None:
        """Route whatever the workers send back within ``timeout`` to its engine, then commit;
        return sooner if a search host answers."""
        searching = list(dict.fromkeys(search.waitable for engine in self.engines for search in engine.searching))
        for message in self._poll_beside(searching, timeout) if searching else self.pool.poll(timeout):
            engine = self._owner.get(message.task_id)
            if engine is None:  # its experiment was removed (cancelled) meanwhile
                continue
            if isinstance(message, Result):
                del self._owner[message.task_id]
                self._guarded(engine, engine.on_result, message)
            else:
                self._guarded(engine, engine.on_progress, message)
        self._flush()

    def _held(self) -> int:
        """Worker slots held for runs whose search still thinks in a host (their task comes next;
        one whose answer is in is asked first, having the fewest tasks in flight)."""
        return sum(not search.answered for engine in self.engines for search in engine.searching)

    def _poll_beside(self, searching: list, timeout: float) -> list[Progress | Result]:
        """The workers' messages within ``timeout``, waited for a slice at a time (``SEARCH_SLICE_S``);
        returns sooner, empty, once a search host's pipe in ``searching`` is readable."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            messages = self.pool.poll(max(0.0, min(SEARCH_SLICE_S, left)))
            if messages or left <= SEARCH_SLICE_S or wait(searching, timeout=0):
                return messages

    def _flush(self) -> None:
        for engine in list(self.engines):
            self._guarded(engine, engine.flush)

    def run_until_done(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        while not all(e.done for e in self.engines) and not should_stop():
            self.fill()
            if all(e.done for e in self.engines):
                break
            self.route()

    @staticmethod
    def _next_task(engine: ExperimentEngine) -> Task | None:
        task = engine.next_task()
        if task is None and engine.in_flight == 0 and not engine.searching and not engine.done:
            raise SchedulerStalled(f"{engine.experiment.name}: no task in flight and none to dispatch")
        return task

    def _guarded(self, engine: ExperimentEngine, call: Callable[..., T], *args) -> T | None:
        try:
            return call(*args)
        except Exception as error:  # one experiment's fault must not stop the others
            self.remove(engine)
            self.on_failure(engine, error)
            return None
