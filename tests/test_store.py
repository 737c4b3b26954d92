"""An experiment's store read from outside its writer: ``stored_summary``."""

from __future__ import annotations

from coopt.services.storage.evaluation_log import COLUMNS
from coopt.services.storage.store import ExperimentStore, StoredSummary, stored_summary


def commit_row(store: ExperimentStore, run_idx: int, seq: int, run_id: str) -> None:
    task_id = f"{run_id}-{seq}"
    store.reserve(run_id, task_id, "search", 10)
    store.commit_evaluation(run_idx, seq, {**dict.fromkeys(COLUMNS), "run_id": run_id, "task_id": task_id, "steps": 10})


def test_without_a_store_there_is_no_summary_and_none_is_created(tmp_path):
    path = tmp_path / "state.sqlite"
    assert stored_summary(path) is None and not path.exists()
    path.touch()  # a file without tables yet
    assert stored_summary(path) is None


def test_rows_and_runs_are_counted_beside_the_writer_and_after_it_without_leaving_the_wal(tmp_path):
    path = tmp_path / "state.sqlite"
    store = ExperimentStore(path)
    for index, run_id in enumerate(("a", "b", "c")):
        store.open_run(run_id, index, 100)
    for seq in range(3):
        commit_row(store, 0, seq, "a")
    commit_row(store, 1, 0, "b")
    store.set_run_status("a", "finished")
    assert stored_summary(path) == StoredSummary(rows=4, finished_runs=1, runs=3)
    store.close()
    assert stored_summary(path) == StoredSummary(rows=4, finished_runs=1, runs=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.sqlite", "state.sqlite.lock"]
