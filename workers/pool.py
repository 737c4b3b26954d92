"""A pool of trainer actors on a local Ray or an existing Ray cluster.

The pool hands tasks to idle actors and turns their streams into a flat list
of :class:`Progress` and :class:`Result` messages. An actor that dies
mid-task is replaced and its task re-run with the same id and seed, so the
coordinator sees exactly one result per task. If the local Ray itself dies
(its raylet or GCS killed), a new one is started and every task that was in
flight re-runs on it, the same way; a joined cluster that stops answering
ends the pool with :class:`~coopt.workers.errors.RayClusterLost` (see
:mod:`coopt.workers.ray_session`).

``stop(task_id)`` asks the actor running a task to end it at its next
progress point (a cancelled experiment's tasks): the actor answers with the
usual Result, carrying the steps used, and becomes idle; a task still queued
is withdrawn instead, and no Result comes.

Workers do not wait for the coordinator between short tasks: each actor
holds a queue (its running task and calls queued behind it, several tasks per
call), deep enough to cover about ``QUEUE_S`` of work at the tasks' measured
length, and refilled once it is half empty, so the coordinator makes one call
per several short tasks; long tasks are not queued (see :func:`queue_depth`).
An actor that runs out of work while another still has tasks queued takes one
back from it (``balance``: the queued task is withdrawn and re-sent), so a
generation's last tasks do not wait behind a long one.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import ray
from ray.exceptions import GetTimeoutError, ObjectLostError, RayActorError

from coopt.workers.actor import TrainerActor
from coopt.workers.errors import RayClusterLost
from coopt.workers.protocol import Progress, Result, Task
from coopt.workers.ray_session import RaySession

log = logging.getLogger(__name__)

# Tasks shorter than this are queued on the actors: between two calls an actor
# waits ~2-6 ms for Ray (0.6 ms between two tasks of one call), and without a
# queue ~10-20 ms for the coordinator, which is 5% of a 0.3 s task (gym-rem 2D
# at full budget) but nothing next to a 14 s one (RoboGrammar). A long task is
# not queued: a task queued behind a running one waits for that actor, where an
# unqueued one goes to whichever actor frees first - which matters to a run
# that asks one design at a time (MCTS), whose every task is on its critical path.
LONG_TASK_S = 1.0
# Queued work per actor, in seconds of its (short) tasks: several tasks per call.
QUEUE_S = 1.0
MAX_DEPTH = 32
# How long a withdraw may take before the task is left where it is.
WITHDRAW_TIMEOUT_S = 10.0


def queue_depth(mean_task_s: float | None) -> int:
    """Tasks an actor holds (running one included): 1 until the tasks are measured and for
    long ones; for short ones as many as fill ``QUEUE_S`` and one more."""
    if mean_task_s is None or mean_task_s >= LONG_TASK_S:
        return 1
    return min(MAX_DEPTH, 1 + math.ceil(QUEUE_S / max(mean_task_s, 1e-9)))


def free_slots(held: int, depth: int) -> int:
    """Tasks to send an actor holding ``held``: none until it is half empty, then up to ``depth``."""
    return depth - held if held <= depth // 2 else 0


@dataclass
class WorkerInfo:
    worker: str
    node_id: str
    pid: int
    tasks: list[str] = field(default_factory=list)  # held, in the order they run: the first is running
    busy_s: float = 0.0
    started_at: float = field(default_factory=time.monotonic)
    busy_since: float = 0.0

    @property
    def task_id(self) -> str | None:
        return next(iter(self.tasks), None)

    def busy_fraction(self, now: float) -> float:
        busy = self.busy_s + (now - self.busy_since if self.tasks else 0.0)
        return busy / max(now - self.started_at, 1e-9)


@dataclass
class Call:
    """One ``train`` call: the worker it went to and its tasks not yet answered or withdrawn."""

    worker: str
    tasks: list[Task]


def _ready(refs: list, at_least: int, timeout: float) -> list:
    """Wait up to ``timeout`` for ``at_least`` of ``refs``, then take whatever else is ready.

    Returning as soon as one stream has something matters: a worker that
    finished must not sit idle until the timeout because others are busy.
    """
    ready, pending = ray.wait(refs, num_returns=max(1, min(at_least, len(refs))), timeout=timeout)
    if ready and pending:  # (none ready: the wait timed out, and a second look would find none either)
        ready += ray.wait(pending, num_returns=len(pending), timeout=0)[0]
    return ready


def _fetch(refs: list) -> list:
    """The values of ``refs``, in one call; a lost actor's or object's error in its place."""
    try:
        return ray.get(refs)
    except (RayActorError, ObjectLostError):
        values: list = []
        for ref in refs:
            try:
                values.append(ray.get(ref))
            except (RayActorError, ObjectLostError) as err:
                values.append(err)
        return values


class WorkerPool:
    """Trainer actors, one per CPU of the cluster unless ``workers`` caps them.

    Actors start asynchronously: one that cannot be placed yet (the cluster is
    full, or a node was lost) waits in Ray's queue and joins the pool when a
    node with a free CPU appears. Without a cap the pool follows the cluster,
    rescanning its CPUs every ``rescan_s`` seconds, so a node that joins gets
    actors and takes work. ``record`` is where a local Ray's processes are
    recorded, so the next start ends them if this process dies without
    shutting them down (:func:`coopt.workers.ray_session.end_leftovers`).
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
        self._streams: dict[object, Call] = {}
        self._waiting: deque[Task] = deque()  # re-runs of tasks whose actor (or Ray) died
        self._task_s: float | None = None  # the tasks' mean length (moving average of wall_s)
        try:
            self._start_actors()
        except BaseException:  # a Ctrl-C while the actors start: the Ray just started is not left running
            self.shutdown()
            raise

    @property
    def size(self) -> int:
        return len(self.info)

    @property
    def depth(self) -> int:
        return queue_depth(self._task_s)

    @property
    def idle(self) -> int:
        """Tasks the pool takes now: the free slots of the actors' queues, less the re-runs waiting."""
        return sum(self._free_slots().values()) - len(self._waiting)

    @property
    def busy(self) -> bool:
        return bool(self._streams or self._waiting or (self._starting and not self.info))

    def submit(self, tasks: list[Task]) -> None:
        """Queue ``tasks`` on the actors, the emptiest first, one call per actor."""
        now, slots = time.monotonic(), self._free_slots()
        batches: dict[str, list[Task]] = {}
        pending = deque(tasks)
        while pending:
            open_ = [name for name, free in slots.items() if free > 0]
            if not open_:
                raise RuntimeError(f"no free worker slot for {len(pending)} tasks")
            for name in sorted(open_, key=lambda n: len(self.info[n].tasks) + len(batches.get(n, ()))):
                if not pending:
                    break
                batches.setdefault(name, []).append(pending.popleft())
                slots[name] -= 1
        for name, batch in batches.items():
            self._send(name, batch, now)

    def balance(self) -> None:
        """Give an actor with nothing to do a task queued behind another's running one."""
        empty = [name for name, info in self.info.items() if not info.tasks]
        while empty:
            donor = max(self.info.values(), key=lambda i: len(i.tasks))
            if len(donor.tasks) < 2:
                return
            taken = self._withdraw(donor.worker, [donor.tasks[-1]])
            if not taken:  # it began meanwhile
                return
            self._send(empty.pop(), taken, time.monotonic())

    def stop(self, task_id: str) -> None:
        """Ask the actor holding ``task_id`` to end it at its next progress point.

        Its Result still comes back (with the steps it used) and frees the
        actor; a task still queued is withdrawn (no Result), and one waiting
        for a re-run is simply dropped. Stopping a task that is not here
        (finished, never submitted) does nothing."""
        self._waiting = deque(t for t in self._waiting if t.task_id != task_id)
        for call in self._streams.values():
            if any(task.task_id == task_id for task in call.tasks):
                if not self._withdraw(call.worker, [task_id]):  # it is running: it ends with a Result
                    self._actors[call.worker].stop.remote(task_id)  # fire and forget
                return

    def poll(self, timeout: float) -> list[Progress | Result]:
        """Messages that arrived within ``timeout`` seconds (possibly none)."""
        if not self._ray_alive():
            self._restart_ray()
            return []
        if time.monotonic() - self._scanned > self._rescan_s:
            self._scale()
        self._collect_started(0.0)
        self._resend_waiting()
        if not self._streams:
            if self._starting:
                self._collect_started(timeout)
            else:
                time.sleep(timeout)
            return []
        ready = _ready(list(self._streams), at_least=1, timeout=timeout)
        messages: list[Progress | Result] = []
        lost: list[tuple[Call, Exception]] = []
        while ready:  # every message already there, one ray.get per round over the streams
            fetched = []
            for stream in ready:
                try:
                    fetched.append((stream, next(stream)))
                except StopIteration as err:  # the actor ended the call with tasks unanswered
                    lost.append((self._streams.pop(stream), err))
            for (stream, _), message in zip(fetched, _fetch([ref for _, ref in fetched])):
                call = self._streams[stream]
                if isinstance(message, Exception):
                    del self._streams[stream]
                    lost.append((call, message))
                    continue
                messages.append(message)
                if isinstance(message, Result):
                    self._answered(stream, call, message)
            again = [stream for stream, _ in fetched if stream in self._streams]
            ready = ray.wait(again, num_returns=len(again), timeout=0)[0] if again else []
        if lost:
            self._waiting.extend(task for call, _ in lost for task in call.tasks)
            if not self._ray_alive():  # not one actor lost: all of Ray
                self._restart_ray()
                return messages
            for call, err in lost:
                if call.worker in self._actors:
                    log.warning(
                        "worker %s lost tasks %s (%s); re-running them",
                        call.worker,
                        ", ".join(t.task_id for t in call.tasks),
                        type(err).__name__,
                    )
                    self._retire(call.worker)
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
        self._session.close()

    def _ray_alive(self) -> bool:
        try:
            return self._session.alive()
        except RayClusterLost:
            self._lost = True
            raise

    def _restart_ray(self) -> None:
        """A new local Ray for the dead one; everything that was in flight re-runs on it."""
        tasks = [task for call in self._streams.values() for task in call.tasks] + list(self._waiting)
        log.warning("the local Ray died; starting a new one and re-running the %d tasks in flight", len(tasks))
        self._streams.clear()
        self._actors.clear()
        self._starting.clear()
        self.info.clear()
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
            started.append(described["pid"])
        if started:
            self._session.note_processes(started)

    def _send(self, name: str, tasks: list[Task], now: float) -> None:
        info = self.info[name]
        if not info.tasks:
            info.busy_since = now
        info.tasks.extend(task.task_id for task in tasks)
        self._streams[self._actors[name].train.remote(tasks)] = Call(name, list(tasks))

    def _free_slots(self) -> dict[str, int]:
        """Per actor, the tasks it takes now (see :func:`free_slots`)."""
        depth = self.depth
        return {name: free_slots(len(info.tasks), depth) for name, info in self.info.items()}

    def _resend_waiting(self) -> None:
        free = sum(self._free_slots().values())
        if self._waiting and free:
            self.submit([self._waiting.popleft() for _ in range(min(free, len(self._waiting)))])

    def _answered(self, stream: object, call: Call, result: Result) -> None:
        """A Result: the task leaves its call and its actor's queue; the moving average learns its length."""
        call.tasks = [task for task in call.tasks if task.task_id != result.task_id]
        if not call.tasks:
            del self._streams[stream]
        self._release(call.worker, [result.task_id])
        self._task_s = result.wall_s if self._task_s is None else 0.9 * self._task_s + 0.1 * result.wall_s

    def _release(self, name: str, task_ids: list[str]) -> None:
        info = self.info.get(name)
        if info is None:
            return
        had = bool(info.tasks)
        info.tasks = [t for t in info.tasks if t not in task_ids]
        if had and not info.tasks:
            info.busy_s += time.monotonic() - info.busy_since

    def _withdraw(self, name: str, task_ids: list[str]) -> list[Task]:
        """Take back those of ``task_ids`` queued on ``name`` that have not begun; they leave its queue."""
        try:
            taken = set(ray.get(self._actors[name].withdraw.remote(task_ids), timeout=WITHDRAW_TIMEOUT_S))
        except (RayActorError, GetTimeoutError):  # a dead actor's tasks come back through poll
            return []
        tasks: list[Task] = []
        for stream, call in list(self._streams.items()):
            if call.worker == name:
                tasks += [task for task in call.tasks if task.task_id in taken]
                call.tasks = [task for task in call.tasks if task.task_id not in taken]
                if not call.tasks:
                    del self._streams[stream]
        self._release(name, list(taken))
        return tasks

    def _retire(self, name: str) -> None:
        """Forget a lost actor for good (so it cannot come back mid-task) and replace it;
        every task it held re-runs."""
        handle = self._actors.pop(name, None)
        if handle is not None:
            ray.kill(handle, no_restart=True)
        self.info.pop(name, None)
        for stream, call in list(self._streams.items()):
            if call.worker == name:
                del self._streams[stream]
                self._waiting.extend(call.tasks)
        self._scale()
