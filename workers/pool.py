"""A pool of trainer actors on a local Ray or an existing Ray cluster.

The pool hands tasks to idle actors and turns their streams into a flat list
of :class:`Progress` and :class:`Result` messages. An actor that dies
mid-task is replaced and its task re-run with the same id and seed, so the
coordinator sees exactly one result per task.
"""

from __future__ import annotations

import logging
import os
import time
from collections import deque
from dataclasses import dataclass, field

import ray
from ray.exceptions import RayActorError

from workers.actor import TrainerActor
from workers.protocol import Progress, Result, Task

log = logging.getLogger(__name__)

# One thread per worker: the study's budgets are per CPU, and oversubscribed
# BLAS/torch threads would make timings meaningless.
THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


@dataclass
class WorkerInfo:
    worker: str
    node_id: str
    pid: int
    task_id: str | None = None
    busy_s: float = 0.0
    started_at: float = field(default_factory=time.monotonic)
    task_started: float = 0.0

    def busy_fraction(self, now: float) -> float:
        busy = self.busy_s + (now - self.task_started if self.task_id else 0.0)
        return busy / max(now - self.started_at, 1e-9)


def start_ray(ray_address: str | None = None) -> None:
    """Start a local Ray (dashboard off) or join the cluster at ``ray_address``."""
    if ray.is_initialized():
        return
    runtime_env = {"env_vars": THREAD_ENV}
    if ray_address:
        ray.init(address=ray_address, runtime_env=runtime_env, log_to_driver=False)
    else:
        ray.init(
            num_cpus=os.cpu_count(),
            include_dashboard=False,
            runtime_env=runtime_env,
            log_to_driver=False,
        )


class WorkerPool:
    def __init__(self, workers: int | None = None, ray_address: str | None = None) -> None:
        start_ray(ray_address)
        count = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._serial = 0
        self._actors: dict[str, ray.actor.ActorHandle] = {}
        self.info: dict[str, WorkerInfo] = {}
        self._idle: deque[str] = deque()
        self._streams: dict[object, tuple[str, Task]] = {}
        self._waiting: deque[Task] = deque()  # re-runs of tasks whose actor died
        for _ in range(count):
            self._spawn()

    @property
    def size(self) -> int:
        return len(self._actors)

    @property
    def idle(self) -> int:
        return len(self._idle) - len(self._waiting)

    @property
    def busy(self) -> bool:
        return bool(self._streams or self._waiting)

    def submit(self, task: Task) -> None:
        if not self._idle:
            raise RuntimeError("no idle worker")
        name = self._idle.popleft()
        info = self.info[name]
        info.task_id, info.task_started = task.task_id, time.monotonic()
        self._streams[self._actors[name].train.remote(task)] = (name, task)

    def poll(self, timeout: float) -> list[Progress | Result]:
        """Messages that arrived within ``timeout`` seconds (possibly none)."""
        while self._waiting and self._idle:
            self.submit(self._waiting.popleft())
        if not self._streams:
            time.sleep(timeout)
            return []
        ready, _ = ray.wait(list(self._streams), num_returns=len(self._streams), timeout=timeout)
        messages: list[Progress | Result] = []
        for stream in ready:
            name, task = self._streams[stream]
            try:
                message = ray.get(next(stream))
            except (RayActorError, StopIteration) as err:
                log.warning("worker %s lost task %s (%s); re-running it", name, task.task_id, err)
                del self._streams[stream]
                self._retire(name)
                self._spawn()
                self._waiting.append(task)
                continue
            messages.append(message)
            if isinstance(message, Result):
                del self._streams[stream]
                self._finish(name)
        return messages

    def actor_pid(self, worker: str) -> int:
        return self.info[worker].pid

    def shutdown(self) -> None:
        for handle in self._actors.values():
            ray.kill(handle)
        self._actors.clear()

    def _spawn(self) -> None:
        name = f"worker-{self._serial}"
        self._serial += 1
        handle = TrainerActor.remote(name)
        described = ray.get(handle.describe.remote())
        self._actors[name] = handle
        self.info[name] = WorkerInfo(name, described["node_id"], described["pid"])
        self._idle.append(name)

    def _finish(self, name: str) -> None:
        info = self.info[name]
        info.busy_s += time.monotonic() - info.task_started
        info.task_id = None
        self._idle.append(name)

    def _retire(self, name: str) -> None:
        self._actors.pop(name, None)
        self.info.pop(name, None)
