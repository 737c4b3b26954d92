"""``coopt run``: one experiment, start to finish, in this process.

The coordinator logic is the same as the service's; this just owns a worker
pool for one experiment and shows a progress bar. Running a spec again into
the same folder resumes it (the stored results are replayed).
"""

from __future__ import annotations

from pathlib import Path

from services.dispatcher import Dispatcher
from services.engine import ExperimentEngine
from services.progress import ProgressBar
from services.spec import Experiment, SpecError
from services.store import ExperimentStore
from workers.pool import WorkerPool


def open_store(experiment: Experiment, out: Path) -> ExperimentStore:
    """The experiment's store under ``out/<name>``; a different spec there is refused."""
    folder = out / experiment.name
    folder.mkdir(parents=True, exist_ok=True)
    store = ExperimentStore(folder / "state.sqlite")
    stored = store.get_meta("spec")
    if stored is None:
        store.set_meta("spec", experiment.spec_json())
    elif stored != experiment.spec_json():
        store.close()
        raise SpecError(f"name: {folder} already holds experiment {experiment.name!r} with a different spec")
    return store


def run_experiment(
    experiment: Experiment,
    out: Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
) -> Path:
    """Run (or resume) ``experiment`` into ``out/<name>``; return that folder."""
    store = open_store(experiment, Path(out))
    folder = store.path.parent
    bar = ProgressBar(experiment.name, experiment.spec.total_steps * len(experiment.runs), enabled=progress)
    try:
        engine = ExperimentEngine(experiment, store, listener=bar.on_event)
        pool = WorkerPool(workers, ray_address)
        try:
            dispatcher = Dispatcher(pool)
            dispatcher.add(engine)
            dispatcher.run_until_done()
        finally:
            pool.shutdown()
        store.set_meta("status", "finished")
        store.export_parquet(folder / "evaluations.parquet")
    finally:
        bar.close()
        store.close()
    from services.report import write_report  # here, so the coordinator's open_store import stays free of matplotlib

    write_report(folder)
    return folder
