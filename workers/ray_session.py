"""The Ray this process works on: started here or joined, watched, and cleaned up after.

coopt either starts a local Ray (``ray.init(address="local")``) or joins a
cluster (``--ray-address``), and either can die under it: the OOM killer
takes the local raylet, a cluster's head goes down. Ray notices late and
badly (measured with Ray 2.60): with the raylet gone, actors fail and new
ones never start, so a pool waits forever; with the GCS gone, calls such as
``ray.cluster_resources()`` block for 60 s and then Ray ends the process
with a C++ fatal error. So the pool asks :meth:`RaySession.alive` before it
talks to Ray, and that question never blocks on a dead Ray:

- **local**: the GCS server and raylet this process started are still
  running (their ``Popen``; no RPC). A local Ray that died is replaced by a
  new one (:meth:`RaySession.restart`); the pool re-runs what was in flight.
- **cluster**: the GCS answered a ping (2 s timeout, every 2 s) within the last
  ``LOST_AFTER_S`` seconds. A lost cluster is the user's to bring back:
  :class:`~coopt.workers.errors.RayClusterLost`, well before Ray's own 60 s.

**Leftovers.** A local Ray's agents outlive a driver killed with -9
(measured: the dashboard and runtime-env agents stay, parent 1, forever).
So a session records what it started - each process's pid and start time -
in a JSON file in the data folder (``RECORD``), and the next start ends the
recorded processes that are still alive *with the same start time* (the very
process; never one that reused its pid, never another user's Ray) before it
starts its own. A record whose owner is still running is left alone.

**Driver messages.** Ray's driver prints every error the cluster publishes
straight to stdout; the one for a dead raylet carries the last 20 lines of
``raylet.out`` (``[state-dump]`` tables). :func:`route_cluster_messages`
logs them instead, one warning line each (the message without the log tail),
so a worker's death stays visible and the dumps never reach the user's log.
A local Ray's start-up notes (``Started a local Ray instance.``, the warning
that token authentication is on: :func:`quiet_local_start`) are not printed.
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import psutil
import ray

from coopt.workers.errors import RayClusterError, RayClusterLost

log = logging.getLogger(__name__)

RECORD = "ray-processes.json"
PING_EVERY_S = 2.0
LOST_AFTER_S = 20.0  # a cluster's GCS silent this long is gone (Ray itself gives up after 60 s)
GCS_TIMEOUT_S = 2.0
MESSAGE_CHARS = 400  # a published error in the log: one line, at most this long
_RAYLET_TAIL = re.compile(r"Last \d+ lines of the Raylet logs:")

# One thread per worker: the study's budgets are per CPU, and oversubscribed
# BLAS/torch threads would make timings meaningless.
THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


@dataclass(frozen=True)
class Recorded:
    """A process by pid and start time: the pair names one process, whatever reuses the pid later."""

    pid: int
    started: float

    @classmethod
    def of(cls, proc: psutil.Process) -> Recorded:
        return cls(proc.pid, proc.create_time())

    def find(self) -> psutil.Process | None:
        try:
            proc = psutil.Process(self.pid)
            if proc.create_time() == self.started and proc.status() != psutil.STATUS_ZOMBIE:
                return proc
        except psutil.Error:
            pass
        return None


def end_leftovers(record: Path) -> int:
    """SIGKILL the processes a dead coopt recorded in ``record`` that are still alive; how many.

    Nothing is touched while the record's owner runs (it is using them), and a
    process counts only with its recorded start time, so a reused pid is
    never hit."""
    try:
        data = json.loads(record.read_text())
        owner = Recorded(**data["owner"])
        processes = [Recorded(**p) for p in data["processes"]]
    except FileNotFoundError:
        return 0
    except (ValueError, KeyError, TypeError) as err:
        log.warning("ignoring %s: not a coopt Ray record (%s)", record, err)
        return 0
    if owner.find() is not None and owner.pid != os.getpid():
        return 0
    ended = 0
    for entry in processes:
        proc = entry.find()
        if proc is not None:
            try:
                proc.send_signal(signal.SIGKILL)
                ended += 1
            except psutil.Error:
                pass
    if ended:
        log.warning("ended %d leftover processes of a dead local Ray (recorded in %s)", ended, record)
    record.unlink(missing_ok=True)
    return ended


class RaySession:
    """The Ray of this process: a local one it started, or the cluster at ``address``.

    ``record`` (a local Ray only) is the file where the session's processes
    are recorded for :func:`end_leftovers`. A Ray that was already running in
    this process when the session started (the test suite's) is used as it is
    and never shut down by the session."""

    def __init__(self, address: str | None = None, record: Path | None = None) -> None:
        self.address = address
        self.record = None if address else record
        self.borrowed = False
        self._answered = self._pinged = 0.0
        self._recorded: set[Recorded] = set()

    def start(self) -> None:
        route_cluster_messages()
        if ray.is_initialized():
            self.borrowed = True
            return
        runtime_env = {"env_vars": THREAD_ENV}
        if self.address:
            check_cluster(self.address)
            _init(address=self.address, runtime_env=runtime_env, log_to_driver=False)
        else:
            if self.record is not None:
                end_leftovers(self.record)
            quiet_local_start()
            _init(
                address="local",  # a new local Ray, never one that happens to run on this machine
                num_cpus=os.cpu_count(),
                include_dashboard=False,
                runtime_env=runtime_env,
                log_to_driver=False,
                logging_level=logging.WARNING,  # not "Started a local Ray instance." on every run
            )
            self._recorded = set()
            self.note_processes()
        self._answered = self._pinged = time.monotonic()

    @property
    def local(self) -> bool:
        return self.address is None

    def alive(self) -> bool:
        """Whether Ray is still there (local: its GCS and raylet run); raises
        :class:`RayClusterLost` when a joined cluster has not answered for ``LOST_AFTER_S``."""
        if self.local:
            node = _local_node()
            return node is not None and not any(
                proc.poll() is not None
                for kind in ("gcs_server", "raylet")
                for proc in (info.process for info in node.all_processes.get(kind, []))
            )
        now = time.monotonic()
        if now - self._pinged >= PING_EVERY_S:
            self._pinged = now
            try:
                _gcs().internal_kv_get(b"coopt-ping", b"coopt", timeout=GCS_TIMEOUT_S)
                self._answered = time.monotonic()
            except Exception:  # noqa: BLE001 - any failure to answer is silence
                pass
        silent = time.monotonic() - self._answered
        if silent > LOST_AFTER_S:
            raise RayClusterLost(
                f"--ray-address {self.address}: the Ray cluster stopped answering {silent:.0f} s ago; "
                "the results so far are stored: run the same command again (with the cluster back) to resume"
            )
        return True

    def cpus(self) -> int | None:
        """The CPUs of the cluster's live nodes, or None when the GCS does not answer in time."""
        try:
            nodes = _gcs().get_all_node_info(timeout=GCS_TIMEOUT_S)
        except Exception:  # noqa: BLE001 - a GCS that does not answer has no news
            return None
        return int(sum(n.resources_total.get("CPU", 0) for n in nodes.values() if n.state == 0))  # 0: ALIVE

    def restart(self) -> None:
        """Replace a dead local Ray with a new one (its leftovers ended)."""
        assert self.local, "only a local Ray is restarted"
        ray.shutdown()
        if self.record is not None and self.record.exists():
            end_leftovers(self.record)
        self.borrowed = False
        self.start()

    def note_processes(self, pids: list[int] = ()) -> None:
        """Add the local node's processes (and ``pids``) to the record."""
        if self.record is None:
            return
        node = _local_node()
        if node is None:
            return
        found: list[psutil.Process] = []
        for pid in [info.process.pid for infos in node.all_processes.values() for info in infos] + list(pids):
            try:
                proc = psutil.Process(pid)
                found.append(proc)
                if proc.name() == "raylet":
                    found += proc.children(recursive=True)  # agents and workers
            except psutil.Error:
                continue
        self._recorded |= {Recorded.of(p) for p in found if p.is_running()}
        me = Recorded.of(psutil.Process())
        payload = {
            "owner": asdict(me),
            "session": node.get_session_dir_path(),
            "processes": [asdict(r) for r in sorted(self._recorded, key=lambda r: r.pid)],
        }
        tmp = self.record.with_suffix(".tmp")
        tmp.write_text(json.dumps(payload, indent=1))
        tmp.replace(self.record)

    def close(self) -> None:
        """Shut down the Ray this session started (a borrowed one stays); forget its record."""
        if self.borrowed:
            return
        ray.shutdown()
        if self.record is not None:
            self.record.unlink(missing_ok=True)


def _init(**options: Any) -> None:
    """``ray.init(**options)``, keeping the SIGINT and SIGTERM handlers this process set itself,
    and leaving nothing running when it is interrupted.

    ``ray.init`` replaces SIGTERM's handler with ``sys.exit(15)``, and the core
    worker it starts puts Ray's C++ crash handler over that (a ``*** SIGTERM
    received ... PC: @`` stack dump, then the exit), so ``coopt run``'s own
    stop (one line, exit 143) would never run; a process without a handler of
    its own (a Python caller of ``coopt.run``) keeps Ray's. Handlers live in
    the main thread only: off it (``coopt serve``'s dispatcher) nothing is
    kept. A SIGTERM that Ray's handler took while ``ray.init`` ran goes to the
    process's own.

    Interrupted in the seconds a local Ray takes to start (a Ctrl-C), Ray
    may not know the processes it started yet, so ``ray.shutdown`` cannot end
    them and its agents would outlive this process, unrecorded: the
    processes that appeared under this one meanwhile are killed."""
    main = threading.current_thread() is threading.main_thread()
    own = {s: h for s in (signal.SIGINT, signal.SIGTERM) if main and callable(h := signal.getsignal(s))}
    before = _descendants() if main else set()
    try:
        ray.init(**options)
    except BaseException as error:
        ray.shutdown()
        _restore(own)
        if main and isinstance(error, (KeyboardInterrupt, SystemExit)):
            for proc in _descendants() - before:
                try:
                    proc.kill()
                except psutil.Error:  # gone meanwhile
                    pass
        if isinstance(error, SystemExit) and error.code == signal.SIGTERM and signal.SIGTERM in own:
            own[signal.SIGTERM](signal.SIGTERM, None)  # Ray's sys.exit(15) for a SIGTERM: the process's stop
        raise
    _restore(own)


def _restore(handlers: dict[int, Callable[..., Any]]) -> None:
    for number, handler in handlers.items():
        signal.signal(number, handler)


def _descendants() -> set[psutil.Process]:
    return set(psutil.Process().children(recursive=True))


def check_cluster(address: str) -> None:
    """Ask the cluster's GCS once before joining it.

    ``ray.init`` retries a refused or missing token for about 20 s and then
    raises a bare "Failed to connect"; Ray's own GCS client answers a caller
    with a wrong or missing token at once, so the user learns which setting
    is wrong (Ray 2.60 heads use token authentication by default).
    """
    from ray._raylet import GcsClient  # Ray's GCS client, as ray.init itself uses it

    try:
        _ = GcsClient(address=address).cluster_id  # asking for it makes the client connect
    except ray.exceptions.AuthenticationError:
        raise RayClusterError(
            f"--ray-address {address}: the Ray cluster refused this process's token; set RAY_AUTH_MODE=token "
            "and RAY_AUTH_TOKEN to the token the cluster's head was started with"
        ) from None
    except Exception as err:  # noqa: BLE001 - any other failure means nothing usable answers there
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RayClusterError(f"--ray-address {address}: no Ray cluster answers there ({first_line})") from None


def quiet_local_start() -> None:
    """Keep Ray's note that it turned token authentication on out of a local run's output.

    With ``RAY_AUTH_MODE`` unset, Ray 2.60 starts a local Ray with token
    authentication (its token in ``~/.ray/auth_token``, made if missing) and
    prints a WARNING saying so on every run, although nobody has anything to
    do about it: only this process and the Ray it starts use the token. The
    line is dropped; the authentication stays as Ray chose it."""
    logger = logging.getLogger("ray._private.authentication.authentication_token_setup")
    if _not_token_note not in logger.filters:
        logger.addFilter(_not_token_note)


def _not_token_note(record: logging.LogRecord) -> bool:
    return not record.getMessage().startswith("Token authentication is enabled for this Ray cluster")


def route_cluster_messages() -> None:
    """Log the errors Ray's driver would print (see the module docstring), one line each.

    Ray has no setting for this: its driver thread ``listen_error_messages``
    calls ``ray._private.worker.print_to_stdstream`` for every published
    error, so that function is wrapped; worker output (``log_to_driver``,
    off here) still goes to the original. Ray's note that it set no SIGTERM
    handler (``ray.init`` off the main thread, as ``coopt serve`` calls it)
    is dropped: the coordinator's own handler stops it gracefully."""
    import ray._private.worker as ray_worker

    original = ray_worker.print_to_stdstream
    if getattr(original, "coopt_routed", False):
        return
    logging.getLogger(ray_worker.__name__).addFilter(
        lambda record: not record.getMessage().startswith("SIGTERM handler is not set")
    )

    def to_log(data: dict, ignore_prefix: bool) -> None:
        if data.get("pid") != "raylet":  # not a published error: worker output
            original(data, ignore_prefix)
            return
        for message in data.get("lines", []):
            text = " ".join(_RAYLET_TAIL.split(str(message))[0].split())  # the tail of raylet.out dropped
            log.warning("Ray: %s", text if len(text) <= MESSAGE_CHARS else text[: MESSAGE_CHARS - 3] + "...")

    to_log.coopt_routed = True  # type: ignore[attr-defined]
    ray_worker.print_to_stdstream = to_log


def _local_node():
    """The node this process started with ``ray.init`` (Ray keeps it in ``_global_node``), or None."""
    node = getattr(ray._private.worker, "_global_node", None)
    return node if node is not None and node.head else None


def _gcs():
    return ray._private.worker.global_worker.gcs_client
