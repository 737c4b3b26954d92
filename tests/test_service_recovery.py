"""Crashes: the coordinator killed with -9 mid-run, a trainer actor killed mid-task, the local Ray's raylet killed.

Either way the experiment finishes by itself with an exact ledger and the very
rows of an uninterrupted ``coopt run`` of the same spec (timing columns aside).
"""

from __future__ import annotations

import os
import signal
import sqlite3

import pandas as pd
import psutil
import pytest

from services.runner import run_experiment
from services.spec import validate
from tests.service_harness import Server, check_ledger, rows, spec, wait_for

CRASH = spec("crash", total_steps=12_000)
# Tasks long enough (20,000 steps each) that a kill lands while one runs.
SLOW = spec(
    "slow",
    seeds=[1],
    strategies=[{"name": "single_phase", "budget_per_design": 1.0}],
    total_steps=100_000,
    problem_params={"quantity": 50, "length": 400},
)


@pytest.fixture(scope="module")
def uninterrupted(ray_session, tmp_path_factory):
    """Reference logs: each spec run straight through by ``coopt run``'s code, on one worker."""
    out = tmp_path_factory.mktemp("reference")
    return {s["name"]: rows(run_experiment(validate(s), out, workers=1, progress=False) / "evaluations.parquet")
            for s in (CRASH, SLOW)}


def test_kill_9_mid_run_then_restart_resumes_and_matches_an_uninterrupted_run(uninterrupted, tmp_path):
    data = tmp_path / "data"
    first = Server(data, "--workers", "2").start()
    try:
        assert first.submit(CRASH).status_code == 201
        expected = len(uninterrupted["crash"])
        at_kill = wait_for(
            lambda: (s := first.status("crash"))["evaluations"] >= expected // 3 and s, 120, "a third of the rows"
        )
        first.kill()
    finally:
        first.stop()
    assert at_kill["status"] == "running" and at_kill["evaluations"] < expected
    with sqlite3.connect(data / "crash" / "state.sqlite") as conn:
        assert conn.execute("SELECT value FROM meta WHERE key = 'status'").fetchone() == ("running",)

    second = Server(data, "--workers", "2").start()
    try:
        status = second.wait_status("crash", "finished", timeout_s=120)
        log = rows(second.parquet("crash"))
    finally:
        second.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["crash"])
    check_ledger(status, log)
    assert (data / "crash" / "evaluations.parquet").is_file()


def test_a_trainer_killed_mid_task_is_replaced_and_its_task_counted_once(uninterrupted, tmp_path):
    server = Server(tmp_path / "data", "--workers", "2").start()
    try:
        assert server.submit(SLOW).status_code == 201
        busy = wait_for(
            lambda: [w for w in server.http.get("/workers").json() if w["task_id"]], 120, "a worker with a task"
        )
        os.kill(busy[0]["pid"], signal.SIGKILL)
        status = server.wait_status("slow", "finished", timeout_s=120)
        log = rows(server.parquet("slow"))
        workers = server.http.get("/workers").json()
    finally:
        server.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["slow"])
    check_ledger(status, log)
    assert busy[0]["worker"] not in {w["worker"] for w in workers} and len(workers) == 2
    assert "lost tasks slow/" in server.log.read_text()  # noticed, and re-run on the replacement


def test_the_local_ray_killed_under_the_service_is_replaced_and_the_experiment_finishes(uninterrupted, tmp_path):
    server = Server(tmp_path / "data", "--workers", "2").start()
    try:
        assert server.submit(CRASH).status_code == 201
        expected = len(uninterrupted["crash"])
        wait_for(lambda: server.status("crash")["evaluations"] >= expected // 3, 120, "a third of the rows")
        (raylet,) = [p for p in psutil.Process(server.process.pid).children(recursive=True) if p.name() == "raylet"]
        raylet.kill()  # by PID, as the OOM killer would
        status = server.wait_status("crash", "finished", timeout_s=150)
        log = rows(server.parquet("crash"))
    finally:
        server.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["crash"])
    check_ledger(status, log)
    output = server.log.read_text()
    assert "the local Ray died; starting a new one" in output and "[state-dump]" not in output
    assert "SIGTERM handler is not set" not in output and "Traceback" not in output
