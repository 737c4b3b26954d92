"""A pool of trainer actors on a local Ray or an existing Ray cluster.

The pool hands tasks to idle actors and turns their streams into a flat list
of :class:`Progress` and :class:`Result` messages. An actor that dies
mid-task is replaced and its task re-run with the same id and seed, so the
coordinator sees exactly one result per task. If the local Ray itself dies
(its raylet or GCS killed), a new one is started and every task that was in
flight re-runs on it, the same way; a joined cluster that stops answering
ends the pool with :class:`~workers.errors.RayClusterLost` (see
:mod:`workers.ray_session`).

``stop(task_id)`` asks the actor running a task to end it at its next
progress point (a cancelled experiment's tasks): the actor answers with the
usual Result, carrying the steps used, and becomes idle.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import ray
from ray.exceptions import ObjectLostError, RayActorError

from workers.actor import TrainerActor
from workers.errors import RayClusterLost
from workers.protocol import Progress, Result, Task
from workers.ray_session import RaySession

log = logging.getLogger(__name__)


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


def _ready(refs: list, at_least: int, timeout: float) -> list:
    """Wait up to ``timeout`` for ``at_least`` of ``refs``, then take whatever else is ready.

    Returning as soon as one stream has something matters: a worker that
    finished must not sit idle until the timeout because others are busy.
    """
    ready, pending = ray.wait(refs, num_returns=max(1, min(at_least, len(refs))), timeout=timeout)
    if pending:
        ready += ray.wait(pending, num_returns=len(pending), timeout=0)[0]
    return ready


class WorkerPool:
    """Trainer actors, one per CPU of the cluster unless ``workers`` caps them.

    Actors start asynchronously: one that cannot be placed yet (the cluster is
    full, or a node was lost) waits in Ray's queue and joins the pool when a
    node with a free CPU appears. Without a cap the pool follows the cluster,
    rescanning its CPUs every ``rescan_s`` seconds, so a node that joins gets
    actors and takes work. ``record`` is where a local Ray's processes are
    recorded, so the next start ends them if this process dies without
    shutting them down (:func:`workers.ray_session.end_leftovers`).
    """

    def __init__(
        self,
        workers: int | None = None,
        ray_address: str | None = None,
        rescan_s: float = 2.0,
        start_timeout_s: float = 120.0,
        record: Path | None = None,
    ) -> None:
        self._session = RaySession(ray_address, record)
        self._session.start()
        self._cap = workers
        self._rescan_s = rescan_s
        self._start_timeout_s = start_timeout_s
        self._scanned = 0.0
        self._serial = 0
        self._lost = False
        self._actors: dict[str, ray.actor.ActorHandle] = {}
        self._starting: dict[ray.ObjectRef, str] = {}
        self.info: dict[str, WorkerInfo] = {}
        self._idle: deque[str] = deque()
        self._streams: dict[object, tuple[str, Task]] = {}
        self._waiting: deque[Task] = deque()  # re-runs of tasks whose actor (or Ray) died
        self._start_actors()

    @property
    def size(self) -> int:
        return len(self.info)

    @property
    def idle(self) -> int:
        return len(self._idle) - len(self._waiting)

    @property
    def busy(self) -> bool:
        return bool(self._streams or self._waiting or (self._starting and not self.info))

    def submit(self, task: Task) -> None:
        if not self._idle:
            raise RuntimeError("no idle worker")
        name = self._idle.popleft()
        info = self.info[name]
        info.task_id, info.task_started = task.task_id, time.monotonic()
        self._streams[self._actors[name].train.remote(task)] = (name, task)

    def stop(self, task_id: str) -> None:
        """Ask the actor running ``task_id`` to end it at its next progress point.

        Its Result still comes back (with the steps it used) and frees the
        actor; a task waiting for a re-run is simply dropped. Stopping a task
        that is not here (finished, never submitted) does nothing."""
        for name, task in self._streams.values():
            if task.task_id == task_id:
                self._actors[name].stop.remote(task_id)  # fire and forget: the Result is the answer
                return
        self._waiting = deque(t for t in self._waiting if t.task_id != task_id)

    def poll(self, timeout: float) -> list[Progress | Result]:
        """Messages that arrived within ``timeout`` seconds (possibly none)."""
        if not self._ray_alive():
            self._restart_ray()
            return []
        if time.monotonic() - self._scanned > self._rescan_s:
            self._scale()
        self._collect_started(0.0)
        while self._waiting and self._idle:
            self.submit(self._waiting.popleft())
        if not self._streams:
            if self._starting:
                self._collect_started(timeout)
            else:
                time.sleep(timeout)
            return []
        ready = _ready(list(self._streams), at_least=1, timeout=timeout)
        messages: list[Progress | Result] = []
        lost: list[tuple[str, Task, Exception]] = []
        for stream in ready:
            name, task = self._streams[stream]
            try:
                message = ray.get(next(stream))
            except (RayActorError, ObjectLostError, StopIteration) as err:
                del self._streams[stream]
                lost.append((name, task, err))
                continue
            messages.append(message)
            if isinstance(message, Result):
                del self._streams[stream]
                self._finish(name)
        if lost:
            self._waiting.extend(task for _, task, _ in lost)
            if not self._ray_alive():  # not one actor lost: all of Ray
                self._restart_ray()
                return messages
            for name, task, err in lost:
                log.warning("worker %s lost task %s (%s); re-running it", name, task.task_id, type(err).__name__)
                self._retire(name)
        return messages

    def actor_pid(self, worker: str) -> int:
        return self.info[worker].pid

    def shutdown(self) -> None:
        """Kill the actors and shut down the Ray this pool started (a joined or borrowed one stays)."""
        if not self._lost:  # a lost cluster is not asked anything: it would not answer
            for handle in self._actors.values():
                ray.kill(handle)
        self._actors.clear()
        self._starting.clear()
        self.info.clear()
        self._idle.clear()
        self._session.close()

    def _ray_alive(self) -> bool:
        try:
            return self._session.alive()
        except RayClusterLost:
            self._lost = True
            raise

    def _restart_ray(self) -> None:
        """A new local Ray for the dead one; everything that was in flight re-runs on it."""
        tasks = [task for _, task in self._streams.values()] + list(self._waiting)
        log.warning("the local Ray died; starting a new one and re-running the %d tasks in flight", len(tasks))
        self._streams.clear()
        self._actors.clear()
        self._starting.clear()
        self.info.clear()
        self._idle.clear()
        self._session.restart()
        self._waiting = deque(tasks)
        self._start_actors()

    def _start_actors(self) -> None:
        self._scale()
        self._collect_started(self._start_timeout_s, at_least=1)
        if not self.info:
            raise RuntimeError(
                f"no trainer actor started within {self._start_timeout_s:.0f} s: no free CPU in the Ray cluster?"
            )

    def _target(self) -> int:
        if self._cap is not None:
            return self._cap
        cpus = self._session.cpus()
        return len(self._actors) if cpus is None else max(1, cpus)

    def _scale(self) -> None:
        """Start actors until alive + starting reaches the target."""
        self._scanned = time.monotonic()
        for _ in range(self._target() - len(self._actors)):
            name = f"worker-{self._serial}"
            self._serial += 1
            handle = TrainerActor.options(scheduling_strategy="SPREAD").remote(name)
            self._actors[name] = handle
            self._starting[handle.describe.remote()] = name

    def _collect_started(self, timeout: float, at_least: int = 0) -> None:
        """Move actors that have come up into the idle queue."""
        if not self._starting:
            return
        started = []
        for ref in _ready(list(self._starting), at_least=at_least, timeout=timeout):
            name = self._starting.pop(ref)
            try:
                described = ray.get(ref)
            except (RayActorError, ObjectLostError):
                self._actors.pop(name, None)
                continue
            self.info[name] = WorkerInfo(name, described["node_id"], described["pid"])
            self._idle.append(name)
            started.append(described["pid"])
        if started:
            self._session.note_processes(started)

    def _finish(self, name: str) -> None:
        info = self.info[name]
        info.busy_s += time.monotonic() - info.task_started
        info.task_id = None
        self._idle.append(name)

    def _retire(self, name: str) -> None:
        """Forget a lost actor for good (so it cannot come back mid-task) and replace it."""
        handle = self._actors.pop(name, None)
        if handle is not None:
            ray.kill(handle, no_restart=True)
        self.info.pop(name, None)
        self._scale()
