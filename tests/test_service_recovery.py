"""Crashes: the coordinator killed with -9 mid-run, a trainer actor killed mid-task, the local Ray's raylet killed.

Either way the experiment finishes by itself with an exact ledger and the very
rows of an uninterrupted ``coopt run`` of the same spec (timing columns aside).
The experiments' episodes pass a gate (tests/gate.py): each kill lands while
the gate holds the run, with tasks in flight, whatever the machine's speed.
"""

from __future__ import annotations

import os
import signal
import sqlite3

import pandas as pd
import psutil
import pytest

from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, validate
from tests.gate import Gate, episodes, gated
from tests.service_harness import Server, check_ledger, rows, spec

CRASH = spec("crash", total_steps=12_000)
ONE_RUN = spec("slow", seeds=[1], strategies=[{"name": "single_phase", "budget_per_design": 1.0}], total_steps=6_000)


@pytest.fixture(scope="module")
def uninterrupted(ray_session, tmp_path_factory):
    """Reference logs: each spec run straight through by ``coopt run``'s code, on one worker, its gate open."""
    out = tmp_path_factory.mktemp("reference")
    gate = Gate(out / "gate")
    gate.open()
    return {
        s["name"]: rows(
            run_experiment(validate(gated(s, gate)), out, workers=1, progress=False) / "evaluations.parquet"
        )
        for s in (CRASH, ONE_RUN)
    }


def hold_at_a_third(server: Server, gate: Gate, spec: dict, expected: int) -> dict:
    """Let experiment ``spec`` go until a third of its ``expected`` rows are in, then hold it there."""

    def reached() -> dict | None:
        status = server.status(spec["name"])
        return status if status["evaluations"] >= expected // 3 else None

    return gate.hold_until(reached, step=6, limit=episodes(spec) // 2, alive=lambda: True)


def test_kill_9_mid_run_then_restart_resumes_and_matches_an_uninterrupted_run(uninterrupted, tmp_path):
    data = tmp_path / "data"
    gate = Gate(tmp_path / "gate")
    first = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        assert first.submit(gated(CRASH, gate)).status_code == 201
        expected = len(uninterrupted["crash"])
        at_kill = hold_at_a_third(first, gate, CRASH, expected)
        first.kill()
    finally:
        first.stop()
        gate.open()
    assert at_kill["status"] == "running" and at_kill["evaluations"] < expected
    with sqlite3.connect(data / "crash" / "state.sqlite") as conn:
        assert conn.execute("SELECT value FROM meta WHERE key = 'status'").fetchone() == ("running",)

    second = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        status = second.wait_status("crash", "finished")
        log = rows(second.parquet("crash"))
    finally:
        second.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["crash"])
    check_ledger(status, log)
    assert (data / "crash" / "evaluations.parquet").is_file()


def test_a_trainer_killed_mid_task_is_replaced_and_its_task_counted_once(uninterrupted, tmp_path):
    gate = Gate(tmp_path / "gate")
    server = Server(tmp_path / "data", "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        assert server.submit(gated(ONE_RUN, gate)).status_code == 201

        def a_held_task() -> list[dict]:
            held = {t.pid for t in gate.waiting()}
            return [w for w in server.http.get("/workers").json() if w["task_id"] and w["pid"] in held]

        busy = gate.hold_until(a_held_task, step=3, limit=episodes(ONE_RUN) // 2, alive=lambda: True)
        os.kill(busy[0]["pid"], signal.SIGKILL)

        def replaced() -> list[dict]:
            workers = server.http.get("/workers").json()
            return workers if len(workers) == 2 and busy[0]["worker"] not in {w["worker"] for w in workers} else []

        gate.hold_until(replaced, step=0, limit=episodes(ONE_RUN) // 2, alive=lambda: True)  # the run still held
        gate.open()
        status = server.wait_status("slow", "finished")
        log = rows(server.parquet("slow"))
    finally:
        server.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["slow"])
    check_ledger(status, log)
    assert "lost tasks slow/" in server.log.read_text()  # noticed, and re-run on the replacement


def test_the_local_ray_killed_under_the_service_is_replaced_and_the_experiment_finishes(uninterrupted, tmp_path):
    gate = Gate(tmp_path / "gate")
    server = Server(tmp_path / "data", "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        assert server.submit(gated(CRASH, gate)).status_code == 201
        hold_at_a_third(server, gate, CRASH, len(uninterrupted["crash"]))
        (raylet,) = [p for p in psutil.Process(server.process.pid).children(recursive=True) if p.name() == "raylet"]
        raylet.kill()  # by PID, as the OOM killer would
        gate.open()
        status = server.wait_status("crash", "finished")
        log = rows(server.parquet("crash"))
    finally:
        server.stop()
    pd.testing.assert_frame_equal(log, uninterrupted["crash"])
    check_ledger(status, log)
    output = server.log.read_text()
    assert "the local Ray died; starting a new one" in output and "[state-dump]" not in output
    assert "SIGTERM handler is not set" not in output and "Traceback" not in output
