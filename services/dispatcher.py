"""Keeps every worker busy with tasks from every experiment, fairly.

Idle workers are filled round robin over the experiments (and, inside each,
round robin over its runs), so no experiment starves another; messages coming
back are routed to the engine that owns the task.
"""

from __future__ import annotations

from collections.abc import Callable

from services.engine import ExperimentEngine
from workers.pool import WorkerPool
from workers.protocol import Result


class Dispatcher:
    def __init__(self, pool: WorkerPool) -> None:
        self.pool = pool
        self.engines: list[ExperimentEngine] = []
        self._owner: dict[str, ExperimentEngine] = {}
        self._turn = 0

    def add(self, engine: ExperimentEngine) -> None:
        self.engines.append(engine)

    def remove(self, engine: ExperimentEngine) -> None:
        self.engines.remove(engine)
        self._owner = {t: e for t, e in self._owner.items() if e is not engine}

    def fill(self) -> None:
        """Hand tasks to idle workers until they are all busy or nobody has work."""
        while self.pool.idle > 0 and self.engines:
            for _ in range(len(self.engines)):
                engine = self.engines[self._turn % len(self.engines)]
                self._turn += 1
                task = engine.next_task()
                if task is not None:
                    self._owner[task.task_id] = engine
                    self.pool.submit(task)
                    break
            else:
                return

    def route(self, timeout: float = 0.2) -> None:
        """Route whatever the workers send back within ``timeout`` to its engine."""
        for message in self.pool.poll(timeout):
            engine = self._owner.get(message.task_id)
            if engine is None:  # its experiment was removed (cancelled) meanwhile
                continue
            if isinstance(message, Result):
                del self._owner[message.task_id]
                engine.on_result(message)
            else:
                engine.on_progress(message)

    def run_until_done(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        while not all(e.done for e in self.engines) and not should_stop():
            self.fill()
            if all(e.done for e in self.engines):
                break
            if not self.pool.busy:
                raise RuntimeError("scheduler stalled: no task in flight and none to dispatch")
            self.route()
