"""The whole pipeline on gym-rem 2D with real Ray, real SQLite and real Parquet, on tiny budgets."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import validate
from coopt.services.storage.evaluation_log import COLUMNS, TIMING_COLUMNS
from coopt.services.storage.store import ExperimentStore
from coopt.workers.actor import Trainer
from tests.service_harness import TINY

SPEC = TINY  # two strategies (one retraining) x two seeds, shared with the service tests


def rows(folder):
    frame = pq.read_table(folder / "evaluations.parquet").to_pandas()
    return frame.drop(columns=list(TIMING_COLUMNS))


@dataclass(frozen=True)
class TimedRun:
    folder: Path
    started: float  # epoch seconds around the whole run_experiment call
    finished: float


@pytest.fixture(scope="module")
def timed_one_worker(ray_session, tmp_path_factory):
    started = time.time()
    folder = run_experiment(validate(SPEC), tmp_path_factory.mktemp("w1"), workers=1, progress=False)
    return TimedRun(folder, started, time.time())


@pytest.fixture(scope="module")
def one_worker(timed_one_worker):
    return timed_one_worker.folder


def test_one_and_two_workers_give_identical_rows(ray_session, one_worker, tmp_path):
    two = run_experiment(validate(SPEC), tmp_path, workers=2, progress=False)
    pd.testing.assert_frame_equal(rows(one_worker), rows(two))


def test_queued_dispatch_writes_the_rows_of_one_task_at_a_time_in_process(one_worker, tmp_path):
    """The pool holds two tasks or more per actor; the same experiment driven one task at a
    time in this process, with no Ray, writes the same rows."""
    store = ExperimentStore(tmp_path / "state.sqlite")
    engine, trainer = ExperimentEngine(validate(SPEC), store), Trainer("in-process")
    while True:
        task = engine.next_task()
        engine.flush()  # as the dispatcher does: the reservation is durable before the task runs
        if task is None:
            break
        engine.on_result(list(trainer.train(task))[-1])
        engine.flush()
    assert engine.done
    store.export_parquet(tmp_path / "evaluations.parquet")
    store.close()
    pd.testing.assert_frame_equal(rows(one_worker), rows(tmp_path))


def test_log_has_every_column_and_matches_the_ledger(one_worker):
    frame = pq.read_table(one_worker / "evaluations.parquet").to_pandas()
    assert list(frame.columns) == COLUMNS
    assert set(frame.run_id) == {
        "single_phase-1-s1",
        "single_phase-1-s2",
        "retrain_every_new_best-0.5-s1",
        "retrain_every_new_best-0.5-s2",
    }
    conn = sqlite3.connect(one_worker / "state.sqlite")
    for run_id, group in frame.groupby("run_id"):
        used = conn.execute("SELECT SUM(used) FROM ledger WHERE run_id = ?", (run_id,)).fetchone()[0]
        assert used == group.steps.sum() == group.steps_total.iloc[-1] <= SPEC["total_steps"]
        assert (group.steps_total.diff().dropna() > 0).all()
    assert conn.execute("SELECT COUNT(*) FROM ledger WHERE used IS NULL").fetchone()[0] == 0
    retrains = frame[frame.phase == "retrain"]
    assert len(retrains) and (retrains.quantity == 6).all()
    assert (frame[frame.phase == "search"].query("strategy != 'single_phase'").quantity == 3).all()


def test_retrains_replay_their_search_training_by_default(one_worker):
    """retrain_seed: search (the study's): on deterministic gym-rem 2D a retrain continues
    its design's search training, so it never scores below it."""
    frame = rows(one_worker)
    assert (frame.retrain_seed == "search").all()
    search = frame[frame.phase == "search"].set_index(["run_id", "design_id"]).fitness
    retrains = frame[frame.phase == "retrain"].set_index(["run_id", "design_id"]).fitness
    assert len(retrains) and (retrains >= search.loc[retrains.index]).all()


def test_rows_carry_the_workers_timestamps_within_the_run(timed_one_worker):
    frame = pq.read_table(timed_one_worker.folder / "evaluations.parquet").to_pandas()
    assert frame.started_at.notna().all() and frame.finished_at.notna().all()
    assert (frame.started_at <= frame.finished_at).all()
    assert frame.started_at.min() >= timed_one_worker.started
    assert frame.finished_at.max() <= timed_one_worker.finished
    assert (frame.finished_at - frame.started_at >= frame.wall_s).all()  # the training lies inside the task
    one = frame.sort_values("started_at")  # one worker runs one task at a time
    assert (one.started_at.to_numpy()[1:] >= one.finished_at.to_numpy()[:-1]).all()
    assert frame.worker.nunique() == 1 and frame.worker.iloc[0].startswith("worker-")


def test_outputs_include_every_figure_and_the_summary(one_worker):
    for figure in ("best_so_far", "every_new_best_minus_end", "p_best_identified", "complexity", "workers"):
        assert (one_worker / "figures" / f"{figure}.png").stat().st_size > 0
    summary = (one_worker / "summary.md").read_text()
    assert "single_phase @ 1" in summary
    assert "## Workers" in summary and "mean over 1 workers" in summary
    assert "retrain_every_new_best @ 0.5" in (one_worker / "summary.csv").read_text()


def test_coopt_report_redraws_from_the_parquet_alone(one_worker, tmp_path):
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "evaluations.parquet").write_bytes((one_worker / "evaluations.parquet").read_bytes())
    done = coopt("report", str(copy), "--format", "png,svg", "--reconstruct-retrain-end", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for figure in ("best_so_far", "every_new_best_minus_end", "p_best_identified", "complexity"):
        assert (copy / "figures" / f"{figure}.svg").exists() and (copy / "figures" / f"{figure}.png").exists()
    assert "reconstructed" in (copy / "summary.md").read_text()


def test_running_again_resumes_from_the_stored_results(ray_session, one_worker):
    before = rows(one_worker)
    run_experiment(validate(SPEC), one_worker.parent, workers=1, progress=False)
    pd.testing.assert_frame_equal(before, rows(one_worker))


def coopt(*args, cwd):
    return subprocess.run([sys.executable, "-m", "coopt.services.cli", *args], cwd=cwd, capture_output=True, text=True)


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "name: x\nproblem: nope\ntotal_steps: 10\nseeds: 1\nstrategies: [{name: single_phase, budget_per_design: 1}]\n",
            "problem: unknown problem",
        ),
        (
            "name: x\nproblem: rem2d\ntotal_steps: 10\nseeds: 1\nstrategies: [{name: single_phase, budget_per_design: 1}]\n",
            "total_steps:",
        ),
        (
            "name: x\nproblem: rem2d\ntotal_steps: 100000\nseeds: 1\nstrategies: [{name: single_phase, budget_per_design: 2}]\n",
            "strategies.0.budget_per_design",
        ),
        (
            "name: x\nproblem: rem2d\ntotal_steps: 100000\nseeds: 1\nstrategies: [{name: single_phase, budget_per_design: 1}]\nwat: 1\n",
            "wat: unknown field",
        ),
        ("name: x\nproblem: rem2d\ntotal_steps: [\n", "spec: not valid YAML"),
    ],
)
def test_cli_bad_input_exits_2_naming_the_field_and_writes_nothing(tmp_path, text, message):
    spec = tmp_path / "spec.yaml"
    spec.write_text(text)
    out = tmp_path / "out"
    done = coopt("run", str(spec), "--out", str(out), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not out.exists()
