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
from ray.exceptions import ObjectLostError, RayActorError

from workers.actor import TrainerActor
from workers.errors import RayClusterError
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


def check_cluster(address: str) -> None:
    """Ask the cluster's GCS once before joining it.

    ``ray.init`` retries a refused or missing token for about 20 s and then
    raises a bare "Failed to connect"; Ray's own GCS client answers a caller
    with a wrong or missing token at once, so the user learns which setting
    is wrong (Ray 2.60 heads use token authentication by default).
    """
    from ray._raylet import GcsClient  # Ray's GCS client, as ray.init itself uses it

    try:
        GcsClient(address=address).cluster_id
    except ray.exceptions.AuthenticationError:
        raise RayClusterError(
            f"--ray-address {address}: the Ray cluster refused this process's token; set RAY_AUTH_MODE=token "
            "and RAY_AUTH_TOKEN to the token the cluster's head was started with"
        ) from None
    except Exception as err:  # noqa: BLE001 - any other failure means nothing usable answers there
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RayClusterError(f"--ray-address {address}: no Ray cluster answers there ({first_line})") from None


def start_ray(ray_address: str | None = None) -> None:
    """Start a local Ray (dashboard off) or join the cluster at ``ray_address``."""
    if ray.is_initialized():
        return
    runtime_env = {"env_vars": THREAD_ENV}
    if ray_address:
        check_cluster(ray_address)
        ray.init(address=ray_address, runtime_env=runtime_env, log_to_driver=False)
    else:
        ray.init(
            address="local",  # a new local Ray, never one that happens to run on this machine
            num_cpus=os.cpu_count(),
            include_dashboard=False,
            runtime_env=runtime_env,
            log_to_driver=False,
        )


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
    actors and takes work.
    """

    def __init__(
        self,
        workers: int | None = None,
        ray_address: str | None = None,
        rescan_s: float = 2.0,
        start_timeout_s: float = 120.0,
    ) -> None:
        start_ray(ray_address)
        self._cap = workers
        self._rescan_s = rescan_s
        self._scanned = 0.0
        self._serial = 0
        self._actors: dict[str, ray.actor.ActorHandle] = {}
        self._starting: dict[ray.ObjectRef, str] = {}
        self.info: dict[str, WorkerInfo] = {}
        self._idle: deque[str] = deque()
        self._streams: dict[object, tuple[str, Task]] = {}
        self._waiting: deque[Task] = deque()  # re-runs of tasks whose actor died
        self._scale()
        self._collect_started(start_timeout_s, at_least=1)
        if not self.info:
            raise RuntimeError(f"no trainer actor started within {start_timeout_s:.0f} s: no free CPU in the Ray cluster?")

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

    def poll(self, timeout: float) -> list[Progress | Result]:
        """Messages that arrived within ``timeout`` seconds (possibly none)."""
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
        for stream in ready:
            name, task = self._streams[stream]
            try:
                message = ray.get(next(stream))
            except (RayActorError, ObjectLostError, StopIteration) as err:
                log.warning("worker %s lost task %s (%s); re-running it", name, task.task_id, type(err).__name__)
                del self._streams[stream]
                self._retire(name)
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
        self._starting.clear()
        self.info.clear()
        self._idle.clear()

    def _target(self) -> int:
        if self._cap is not None:
            return self._cap
        return max(1, int(ray.cluster_resources().get("CPU", 1)))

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
        for ref in _ready(list(self._starting), at_least=at_least, timeout=timeout):
            name = self._starting.pop(ref)
            try:
                described = ray.get(ref)
            except (RayActorError, ObjectLostError):
                self._actors.pop(name, None)
                continue
            self.info[name] = WorkerInfo(name, described["node_id"], described["pid"])
            self._idle.append(name)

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
