"""``coopt run``: one experiment, start to finish, in this process.

The coordinator logic is the same as the service's; this just owns a worker
pool for one experiment and shows a progress bar. Running a spec again into
the same folder resumes it (the stored results are replayed).
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

from coopt.services.analysis import LOG_NAME
from coopt.services.client.progress import ProgressBar
from coopt.services.experiment.dispatcher import Dispatcher
from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.search_hosts import SearchHosts
from coopt.services.experiment.spec import Experiment, SpecError
from coopt.services.storage.store import STORE_NAME, ExperimentStore
from coopt.workers.pool import WorkerPool
from coopt.workers.ray_session import RECORD, check_cluster


def open_store(experiment: Experiment, out: Path) -> ExperimentStore:
    """The experiment's store under ``out/<name>``; a different spec there is refused."""
    folder = out / experiment.name
    folder.mkdir(parents=True, exist_ok=True)
    store = ExperimentStore(folder / STORE_NAME)
    stored = store.get_meta("spec")
    if stored is None:
        store.set_meta("spec", experiment.spec_json())
    elif json.loads(stored) != json.loads(experiment.spec_json()):  # as values: key order is no change
        store.close()
        raise SpecError(f"name: {folder} already holds experiment {experiment.name!r} with a different spec")
    return store


@dataclass(frozen=True)
class WorkerReport:
    worker: str
    node_id: str
    pid: int
    busy_fraction: float
    peak_rss_mb: float | None  # None when the worker runs on another machine


@dataclass(frozen=True)
class Drive:
    """What driving an experiment to its end took: the dispatch loop's time (Ray's
    start-up apart), this process's CPU seconds in it (the coordinator's cost, Ray's
    driver threads included) and each worker's share of it, for the benchmarks and the notes."""

    seconds: float
    startup_s: float
    workers: list[WorkerReport]
    cpu_s: float = 0.0


def drive(engine: ExperimentEngine, *, workers: int | None = None, ray_address: str | None = None) -> Drive:
    """Start a worker pool, dispatch ``engine``'s runs until they are done, stop the pool.

    A local Ray's processes are recorded in the experiment's folder, so a run
    killed with -9 has its leftovers ended by the next ``coopt run`` of it."""
    start = time.perf_counter()
    pool = WorkerPool(workers, ray_address, record=engine.store.path.parent / RECORD)
    started, cpu = time.perf_counter(), time.process_time()
    try:
        dispatcher = Dispatcher(pool)
        dispatcher.add(engine)
        dispatcher.run_until_done()
        seconds, cpu_s = time.perf_counter() - started, time.process_time() - cpu
        now = time.monotonic()
        reports = [
            WorkerReport(i.worker, i.node_id, i.pid, i.busy_fraction(now), _peak_rss_mb(i.pid))
            for i in pool.info.values()
        ]
    finally:
        pool.shutdown()
    return Drive(seconds, started - start, reports, cpu_s)


def _peak_rss_mb(pid: int) -> float | None:
    """Peak resident set (VmHWM) of a process on this machine, in MB."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    return next((int(line.split()[1]) / 1024 for line in status.splitlines() if line.startswith("VmHWM:")), None)


def has_work(store: ExperimentStore, experiment: Experiment) -> bool:
    """Whether a run of ``experiment`` is not finished in ``store``. A spec run again after it
    finished has nothing to dispatch, so it starts no Ray (seconds, and processes, for nothing):
    its log and report are only written again."""
    finished = {run.run_id for run in store.run_summaries() if run.status == "finished"}
    return any(config.run_id not in finished for config in experiment.runs)


def run_experiment(
    experiment: Experiment,
    out: Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
) -> Path:
    """Run (or resume) ``experiment`` into ``out/<name>``; return that folder."""
    if ray_address:
        check_cluster(ray_address)  # a refused token fails at once, before anything is written
    store = open_store(experiment, Path(out))
    folder = store.path.parent
    try:
        runs = len(experiment.runs)
        if has_work(store, experiment):
            bar = ProgressBar(experiment.name, runs, experiment.spec.total_steps, progress)
            with closing(bar), SearchHosts() as hosts:  # slow searches think there, off the dispatch loop
                engine = ExperimentEngine(experiment, store, listener=bar.on_event, search_hosts=hosts)
                drive(engine, workers=workers, ray_address=ray_address)
        elif progress:
            which = "its run is" if runs == 1 else f"all {runs} runs are"
            print(f"{experiment.name}: {which} finished in {folder}; nothing to run", file=sys.stderr)
        store.set_meta("status", "finished")
        store.export_parquet(folder / LOG_NAME)
    finally:
        store.close()
    # imported here, so the coordinator's open_store import stays free of matplotlib
    from coopt.services.analysis.report import write_report

    write_report(folder)
    return folder
