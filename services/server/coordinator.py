"""The coordinator: the one process that owns every experiment under a data folder.

One writer keeps the ledger exact, so everything that changes state happens
on one thread, the *dispatcher thread*: it owns the worker pool, the
:class:`~coopt.services.experiment.dispatcher.Dispatcher`, and every running experiment's
store and engine. The API's threads never write; they read what that thread
publishes (each experiment's status, rendered to JSON once per change, and
its durable events), read-only SQLite connections (WAL shows them every
committed row and never a half-written one) and exported files, and they ask
for changes (start, cancel) through a command queue.

Experiments live in ``DATA/<name>/`` exactly as ``coopt run`` lays them out,
plus a ``status`` in the store's meta table, written before it is acted on.
On start-up every experiment whose status is ``running`` resumes by replay
(see :mod:`coopt.services.experiment.engine`): tasks that were in flight are dispatched again
with the same ids and seeds, and the ledger counts them once. Folders that
``coopt run`` left unfinished are shown as ``incomplete`` and left alone, so
no experiment ever has two writers; the OS enforces it (see
:mod:`coopt.services.storage.writer_lock`): a second coordinator on the same data folder is
refused, and a folder a live ``coopt run`` is writing is skipped, with a
logged reason. A stopped experiment can be deleted, folder and all, which
frees its name.

Events: the engine's events are translated into the API's
:class:`~coopt.services.server.schemas.Event` and fanned out to Server-Sent-Event
subscribers. The durable ones (a committed row, a new best, a run or the
experiment finishing) are kept per experiment and replayed to every new
subscriber, so a page opened mid-run draws the whole curve; the live ones
(task started, progress, raw result) are only sent.
"""

from __future__ import annotations

import asyncio
import csv
import gc
import io
import json
import logging
import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from pydantic import ValidationError

from coopt.services.analysis import FIGURES_FOLDER, LOG_NAME, SUMMARY_NAME, SUMMARY_TABLE_NAME
from coopt.services.analysis.figures import FIGURES
from coopt.services.experiment.dispatcher import Dispatcher
from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.runner import open_store
from coopt.services.experiment.search_hosts import SearchHosts
from coopt.services.experiment.spec import Experiment, ExperimentSpec, SpecError, validate
from coopt.services.server.designs import DesignPictures, Format, Phase
from coopt.services.server.errors import ServiceError
from coopt.services.server.events import (
    EVENT_COLUMNS,
    StreamEvent,
    Subscription,
    finite_values,
    row_events,
)
from coopt.services.server.record import ExperimentRecord
from coopt.services.server.schemas import (
    TERMINAL_STATES,
    Health,
    Limits,
    Summary,
    WorkerStatus,
)
from coopt.services.server.status import render_status
from coopt.services.storage.store import (
    STORE_NAME,
    ExperimentStore,
    evaluation_rows,
    evaluations_table,
    open_read_only,
    write_parquet,
    writer_lock,
)
from coopt.services.storage.writer_lock import FolderLocked, WriterLock
from coopt.workers.errors import RayClusterLost
from coopt.workers.pool import WorkerPool
from coopt.workers.ray_session import RECORD, end_leftovers

log = logging.getLogger(__name__)

POLL_S = 0.1  # longest wait for worker messages or commands
SNAPSHOT_EVERY_S = 0.25  # a running experiment's status is re-rendered at most this often
TERMINAL = frozenset(TERMINAL_STATES)
STOPPED = TERMINAL | {"incomplete"}  # what may be deleted


class Coordinator:
    def __init__(
        self,
        data_dir: Path,
        *,
        workers: int | None = None,
        ray_address: str | None = None,
        limits: Limits = Limits(),
    ) -> None:
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self._claim = WriterLock(
            self.data_dir / ".coordinator.lock", f"--data: {self.data_dir} is served by another coordinator"
        )
        self.workers = workers
        self.ray_address = ray_address
        self.limits = limits
        self.pool_state = "idle"
        self.pool_error: str | None = None
        self._epoch = uuid.uuid4().hex[:8]  # event ids are only comparable within one coordinator's life
        self._records: dict[str, ExperimentRecord] = {}
        self._lock = threading.RLock()  # records, statuses, histories, subscribers
        self._commands: queue.Queue[Callable[[], None]] = queue.Queue()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._pool: WorkerPool | None = None
        self._dispatcher: Dispatcher | None = None
        self._search_hosts = SearchHosts()  # slow searches think there, off the dispatcher thread
        self._report_lock = threading.Lock()  # one report at a time, and the live report folders
        self._live_rows: dict[str, int] = {}
        self._pictures = DesignPictures()

    # ---- life cycle ----------------------------------------------------------------

    def start(self) -> None:
        """Load every experiment of the data folder, queue the unfinished ones, start dispatching."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        end_leftovers(self.data_dir / RECORD)  # a coordinator killed with -9 left its local Ray's agents
        for path in sorted(self.data_dir.glob(f"*/{STORE_NAME}")):
            try:
                record = self._load(path.parent)
            except FolderLocked as err:
                log.warning("skipping %s; restart the coordinator once that process has ended to see it", err)
                continue
            if record is None:
                continue
            self._records[record.name] = record
            if record.status == "running":
                log.info("resuming %s", record.name)
                self._commands.put(partial(self._start, record))
        _settle_heap()
        self._thread = threading.Thread(target=self._loop, name="coopt-dispatcher", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop dispatching; running experiments stay ``running`` and resume on the next start."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join()
        self._claim.release()

    # ---- what the API asks ---------------------------------------------------------

    def submit(self, experiment: Experiment) -> bytes:
        """Register and persist a new experiment, then queue it; returns its status JSON."""
        with self._lock:
            name = experiment.name
            if name in self._records or (self.data_dir / name).exists():
                raise ServiceError(409, f"name: experiment {name!r} already exists")
            running = sum(r.status == "running" for r in self._records.values())
            if running >= self.limits.max_experiments:
                raise ServiceError(
                    429, f"max_experiments: {running} experiments are running, the limit; cancel one or wait"
                )
            store = open_store(experiment, self.data_dir)
            now = time.time()
            store.set_meta("submitted_at", repr(now))
            store.set_meta("status", "running")
            record = ExperimentRecord(
                name, store.path.parent, experiment, "running", submitted_at=now, store=store, history=[]
            )
            self._render(record, store)
            self._records[name] = record
        self._commands.put(partial(self._start, record))
        return record.snapshot

    def cancel(self, name: str, timeout_s: float = 30.0) -> bytes:
        record = self._record(name)
        if record.status not in ("running", "cancelled"):
            raise ServiceError(
                409, f"status: experiment {name!r} is {record.status}; only a running one can be cancelled"
            )
        done = threading.Event()

        def command() -> None:
            try:
                if record.status == "running":
                    self._stop_experiment(record, "cancelled")
            finally:
                done.set()

        self._commands.put(command)
        if not done.wait(timeout_s):
            raise ServiceError(503, "cancel: the coordinator is busy (starting workers?); try again")
        return record.snapshot

    def delete(self, name: str) -> None:
        """Remove a stopped experiment, folder and all, so that its name can be used again."""
        with self._lock:
            record = self._record(name)
            if record.status not in STOPPED:
                raise ServiceError(
                    409,
                    f"status: experiment {name!r} is {record.status}; cancel it first, only a stopped one can be deleted",
                )
            try:
                lock = writer_lock(record.folder / STORE_NAME)
            except FolderLocked as err:
                raise ServiceError(409, f"status: experiment {name!r} is {record.status}, but {err}") from None
            del self._records[name]
            self._live_rows.pop(name, None)
        try:
            with self._report_lock, self._pictures.lock:  # no report, no picture is being drawn into it
                shutil.rmtree(record.folder)
                self._pictures.forget(record.folder)
        finally:
            lock.release()

    def status(self, name: str) -> bytes:
        return self._record(name).snapshot

    def statuses(self) -> bytes:
        with self._lock:
            snapshots = [r.snapshot for r in self._records.values()]
        return b"[" + b",".join(snapshots) + b"]"

    def health(self) -> Health:
        with self._lock:
            running = sum(r.status == "running" for r in self._records.values())
        pool = self._pool
        return Health(
            status="ok",
            pool=self.pool_state,  # type: ignore[arg-type]
            pool_error=self.pool_error,
            workers=pool.size if pool else 0,
            experiments_running=running,
        )

    def workers_status(self) -> list[WorkerStatus]:
        pool = self._pool
        if pool is None:
            return []
        now = time.monotonic()
        return [
            WorkerStatus(
                worker=info.worker,
                node_id=info.node_id,
                pid=info.pid,
                task_id=info.task_id,
                experiment=info.task_id.split("/", 1)[0] if info.task_id else None,
                busy_fraction=min(1.0, max(0.0, info.busy_fraction(now))),
            )
            for info in tuple(pool.info.values())
        ]

    def subscribe(
        self, name: str, loop: asyncio.AbstractEventLoop, last_event_id: str | None
    ) -> tuple[list[StreamEvent], Subscription | None]:
        """The durable events after ``last_event_id`` (all of them for a new client), and a
        subscription to what follows (None once the experiment has stopped)."""
        record = self._record(name)
        if record.history is None:
            history = self._history_from_store(record)
            with self._lock:
                if record.history is None:
                    record.history = history
        with self._lock:
            assert record.history is not None
            start = 0
            epoch, _, seq = (last_event_id or "").partition("-")
            if epoch == self._epoch and seq.isdigit():
                start = int(seq) + 1
            backlog = record.history[start:]
            if record.status != "running":
                return backlog, None
            subscription = Subscription(loop)
            record.subscribers.add(subscription)
            return backlog, subscription

    def unsubscribe(self, name: str, subscription: Subscription) -> None:
        with self._lock:
            record = self._records.get(name)  # None once deleted
            if record is not None:
                record.subscribers.discard(subscription)

    def evaluations(self, name: str) -> Path | bytes:
        """The Parquet log: the exported file of a stopped experiment, a fresh snapshot otherwise."""
        record = self._record(name)
        exported = record.folder / LOG_NAME
        if record.status in TERMINAL and exported.is_file():
            return exported
        buffer = io.BytesIO()
        pq.write_table(self._read_table(record), buffer)
        return buffer.getvalue()

    def figure(self, name: str, figure: str) -> Path:
        if figure not in FIGURES:
            raise ServiceError(404, f"figure: unknown figure {figure!r}; known: {', '.join(FIGURES)}")
        return self._report_folder(self._record(name)) / FIGURES_FOLDER / f"{figure}.png"

    def design(self, name: str, run_id: str, design_id: int, phase: Phase | None, format: Format) -> Path:
        """A logged design as ``coopt render`` draws it: a GIF of its episode or a PNG of its last frame
        (:mod:`coopt.services.server.designs`)."""
        return self._pictures.picture(self._record(name), run_id, design_id, phase, format)

    def summary(self, name: str) -> Summary:
        record = self._record(name)
        folder = self._report_folder(record)
        with open(folder / SUMMARY_TABLE_NAME, newline="") as file:
            table = [{k: _cell(v) for k, v in row.items()} for row in csv.DictReader(file)]
        return Summary(id=name, status=record.status, markdown=(folder / SUMMARY_NAME).read_text(), table=table)  # type: ignore[arg-type]

    # ---- loading -------------------------------------------------------------------

    def _record(self, name: str) -> ExperimentRecord:
        record = self._records.get(name)
        if record is None:
            raise ServiceError(404, f"id: no experiment {name!r}")
        return record

    def _load(self, folder: Path) -> ExperimentRecord | None:
        store = ExperimentStore(folder / STORE_NAME)
        try:
            spec = store.get_meta("spec")
            if spec is None:
                return None
            try:
                experiment = validate(ExperimentSpec.model_validate_json(spec))
            except (SpecError, ValidationError) as err:
                log.warning("skipping %s: its spec no longer validates (%s)", folder, err)
                return None
            status = store.get_meta("status") or "incomplete"
            record = ExperimentRecord(
                experiment.name,
                folder,
                experiment,
                status,
                error=store.get_meta("error"),
                submitted_at=_float(store.get_meta("submitted_at")),
                finished_at=_float(store.get_meta("finished_at")),
            )
            self._render(record, store)
            if status == "running":
                record.store, record.history, store = store, [], None
            return record
        finally:
            if store is not None:
                store.close()

    def _history_from_store(self, record: ExperimentRecord) -> list[StreamEvent]:
        """A stopped experiment's durable events, rebuilt from its rows (as the engine sent them)."""
        conn = open_read_only(record.folder / STORE_NAME)
        try:
            rows = evaluation_rows(conn, EVENT_COLUMNS)
        finally:
            conn.close()
        events = [(kind, data) for row in rows for kind, data in row_events(row)]
        summary = json.loads(record.snapshot)
        for run in summary["runs"]:
            if run["status"] == "finished":
                events.append(("run_finished", {"run_id": run["run_id"], "unused_steps": run["ledger"]["remaining"]}))
        events.append(("status", self._status_data(record)))
        return [self._event(record, kind, data, seq) for seq, (kind, data) in enumerate(events)]

    # ---- the dispatcher thread -----------------------------------------------------

    def _loop(self) -> None:
        try:
            while not self._stopping.is_set():
                self._run_commands(wait=0.0 if self._dispatching else POLL_S)
                if self._dispatching:
                    assert self._dispatcher is not None
                    self._dispatcher.fill()
                    self._dispatcher.route(POLL_S)
                    self._finish_done()
                self._render_dirty()
        except RayClusterLost as err:  # the cluster's to bring back; running experiments resume then
            log.error("%s", err)
            self.pool_state, self.pool_error = "failed", str(err)
        except Exception as err:
            log.exception("the dispatcher thread failed; running experiments resume on the next start")
            self.pool_state, self.pool_error = "failed", f"{type(err).__name__}: {err}"
            raise
        finally:
            if self._pool is not None:
                self._pool.shutdown()  # and the Ray it started, from this thread, which started it
            self._search_hosts.close()
            with self._lock:
                for record in self._records.values():
                    if record.store is not None:
                        record.store.close()
                        record.store = None

    @property
    def _dispatching(self) -> bool:
        """Experiments to serve, or tasks still coming back (a cancelled one's, stopping: their
        workers are free only once their results are in)."""
        return self._dispatcher is not None and (bool(self._dispatcher.engines) or self._dispatcher.pool.busy)

    def _run_commands(self, wait: float) -> None:
        try:
            command = self._commands.get(timeout=wait) if wait > 0 else self._commands.get_nowait()
        except queue.Empty:
            return
        while True:
            command()
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return

    def _ensure_dispatcher(self) -> Dispatcher:
        if self._dispatcher is None:
            self.pool_state, self.pool_error = "starting", None
            try:
                self._pool = WorkerPool(self.workers, self.ray_address, record=self.data_dir / RECORD)
            except Exception as err:
                self.pool_state, self.pool_error = "failed", f"{type(err).__name__}: {err}"
                raise
            self._dispatcher = Dispatcher(self._pool, on_failure=self._engine_failed)
            _settle_heap()  # Ray's client, just built
            self.pool_state = "ready"
        return self._dispatcher

    def _start(self, record: ExperimentRecord) -> None:
        if record.status != "running":  # cancelled while queued
            return
        try:
            dispatcher = self._ensure_dispatcher()
        except Exception as err:
            self._stop_experiment(record, "failed", f"workers: {self.pool_error or err}")
            return
        try:
            record.engine = ExperimentEngine(
                record.experiment,
                record.store,
                listener=partial(self._on_event, record),
                search_hosts=self._search_hosts,
            )
        except Exception as err:
            log.exception("cannot start %s", record.name)
            self._stop_experiment(record, "failed", f"{type(err).__name__}: {err}")
            return
        dispatcher.add(record.engine)
        record.dirty = True

    def _engine_failed(self, engine: ExperimentEngine, error: Exception) -> None:
        log.error("experiment %s failed", engine.experiment.name, exc_info=error)
        record = self._records[engine.experiment.name]
        self._stop_experiment(record, "failed", f"{type(error).__name__}: {error}")

    def _finish_done(self) -> None:
        assert self._dispatcher is not None
        for engine in [e for e in self._dispatcher.engines if e.done]:
            self._dispatcher.remove(engine)
            self._finalize(self._records[engine.experiment.name], "finished")

    def _stop_experiment(self, record: ExperimentRecord, status: str, error: str | None = None) -> None:
        """Cancel or fail: stop dispatching and give back every unsettled reservation."""
        assert record.store is not None
        if record.engine is not None:
            if self._dispatcher is not None:
                self._dispatcher.remove(record.engine)
            record.engine.stop(status)
        else:
            record.store.release_unsettled()
        self._finalize(record, status, error)

    def _finalize(self, record: ExperimentRecord, status: str, error: str | None = None) -> None:
        """Export the log, then record the status: a crash in between just resumes and redoes this."""
        store = record.store
        assert store is not None
        store.export_parquet(record.folder / LOG_NAME)
        now = time.time()
        if error is not None:
            store.set_meta("error", error)
        store.set_meta("finished_at", repr(now))
        store.set_meta("status", status)
        with self._lock:  # closed under the lock: a delete that sees the status finds the folder free
            record.status, record.error, record.finished_at = status, error, now
            self._render(record, store)
            store.close()
            record.store, record.engine = None, None
            self._publish(record, "status", self._status_data(record), durable=True)
            record.subscribers.clear()

    def _on_event(self, record: ExperimentRecord, kind: str, data: dict[str, Any]) -> None:
        """The engine's listener: translate, keep the durable events, fan out."""
        record.dirty = True
        if kind == "evaluation":
            for event_kind, event_data in row_events(data):
                self._publish(record, event_kind, event_data, durable=True)
        elif kind == "run_finished":
            self._publish(record, kind, data, durable=True)
        else:  # task_started, progress, result
            self._publish(record, kind, finite_values(data), durable=False)

    def _publish(self, record: ExperimentRecord, kind: str, data: dict[str, Any], durable: bool) -> None:
        if not durable and not record.subscribers:
            return  # a live event nobody listens to costs nothing
        with self._lock:
            seq = None
            if durable and record.history is not None:
                seq = len(record.history)
            event = self._event(record, kind, data, seq)
            if seq is not None:
                assert record.history is not None
                record.history.append(event)
            for subscription in record.subscribers:
                subscription.push(event)

    def _event(self, record: ExperimentRecord, kind: str, data: dict[str, Any], seq: int | None) -> StreamEvent:
        payload = json.dumps({"kind": kind, "experiment": record.name, "data": data}, allow_nan=False)
        return StreamEvent(None if seq is None else f"{self._epoch}-{seq}", kind, payload)

    def _status_data(self, record: ExperimentRecord) -> dict[str, Any]:
        return {"status": record.status, "error": record.error}

    def _render_dirty(self) -> None:
        now = time.monotonic()
        for record in list(self._records.values()):
            if record.dirty and record.store is not None and now - record.rendered_at >= SNAPSHOT_EVERY_S:
                self._render(record, record.store)

    def _render(self, record: ExperimentRecord, store: ExperimentStore) -> None:
        record.dirty, record.rendered_at = False, time.monotonic()
        record.snapshot = render_status(record, store.run_summaries()).model_dump_json().encode()

    # ---- reports -------------------------------------------------------------------

    def _read_table(self, record: ExperimentRecord):
        conn = open_read_only(record.folder / STORE_NAME)
        try:
            return evaluations_table(conn)
        finally:
            conn.close()

    def _report_folder(self, record: ExperimentRecord) -> Path:
        """Where the experiment's figures and summary are, drawing them when out of date.

        Reports are drawn when first asked for, not when an experiment stops:
        drawing takes a core for seconds, which belongs to the running
        experiments unless a researcher is waiting for the figures. A stopped
        experiment's report sits beside its Parquet log, as ``coopt run``
        writes it; a running one's is drawn into ``live/<name>/`` from a snapshot of
        the rows, again only when rows were added since."""
        with self._report_lock:
            exported = record.folder / LOG_NAME
            if record.status in TERMINAL and exported.is_file():
                summary = record.folder / SUMMARY_NAME
                if not summary.is_file() or summary.stat().st_mtime < exported.stat().st_mtime:
                    draw_report(record.folder)
                return record.folder
            table = self._read_table(record)
            if not table.num_rows:
                raise ServiceError(409, "evaluations: no rows yet, so no figures")
            live = record.folder / "live" / record.name  # the report is titled by its folder's name
            if self._live_rows.get(record.name) != table.num_rows:
                live.mkdir(parents=True, exist_ok=True)
                write_parquet(table, live / LOG_NAME)
                draw_report(live)
                self._live_rows[record.name] = table.num_rows
            return live


def _settle_heap() -> None:
    """Put what start-up built (the modules, Ray's client) out of the garbage collector's sight.

    They live as long as the process, yet every full collection walks them
    all: some 200,000 objects, tens of milliseconds with the GIL held, which
    every request in flight waits out (the status route's p99). Collected once
    first, so no garbage is frozen with them."""
    gc.collect()
    gc.freeze()


def draw_report(folder: Path) -> None:
    """``coopt report`` in a child process: in the coordinator, the figures' bootstrap would
    hold the GIL (stalling dispatch and the API) and leave matplotlib's memory behind."""
    done = subprocess.run(
        [sys.executable, "-m", "coopt.services.cli", "report", str(folder)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or [f"exited with {done.returncode}"]
        raise ServiceError(409, f"report: {lines[-1].removeprefix('coopt: error: ')}")


def _cell(text: str) -> float | str | None:
    """A summary.csv cell as JSON has it: a number, text, or null (empty, NaN, infinite)."""
    try:
        value = float(text)
    except ValueError:
        return text or None
    return value if math.isfinite(value) else None


def _float(text: str | None) -> float | None:
    return None if text is None else float(text)
