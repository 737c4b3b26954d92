"""Ctrl-C and SIGTERM on a real ``coopt run`` and SIGTERM on a real ``coopt serve``, each held mid-run.

The runs' episodes pass a gate (tests/gate.py), so the signal lands while the
run is held with rows stored, whatever the machine's speed. A stop does not
wait for the gate: the workers waiting in it are killed with the local Ray,
so the gate stays shut until the stop is over; only the resumed run opens it.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from contextlib import closing
from pathlib import Path

import matplotlib
import pandas as pd
import pytest
import yaml

from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS
from coopt.services.storage.store import stored_summary
from coopt.workers.ray_session import RECORD, Recorded
from tests.gate import Gate, episodes, gated
from tests.service_harness import ROOT, Server, rows, spec

# pymunk: the stop is under test, not the physics, and it is 4x faster than Box2D
SPEC = spec("signals", problem_params={"quantity": 6, "length": 100, "engine": "pymunk"})
RUNS = len(SPEC["seeds"]) * len(SPEC["strategies"])
LIMIT = episodes(SPEC) // 2  # the gate lets fewer episodes through than the runs take: it holds them


def start_run(tmp_path: Path, out: Path, gate: Gate) -> subprocess.Popen:
    """``coopt run --quiet`` in a session of its own (as a terminal's job), RAY_AUTH_MODE unset, so
    a local Ray starts as a user's does (its token in this test's HOME)."""
    path = tmp_path / "signals.yaml"
    path.write_text(yaml.safe_dump(gated(SPEC, gate)))
    env = {k: v for k, v in os.environ.items() if k != "RAY_AUTH_MODE"}
    env.update(HOME=str(tmp_path), MPLCONFIGDIR=matplotlib.get_configdir(), MPLBACKEND="Agg")
    return subprocess.Popen(
        [sys.executable, "-m", "coopt.services.cli", "run", str(path), "--out", str(out), "--workers", "2", "--quiet"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def stored(state: Path) -> tuple[int, int]:
    """Committed rows and finished runs in ``state`` ((0, 0) before its tables exist)."""
    held = stored_summary(state)
    return (0, 0) if held is None else (held.rows, held.finished_runs)


def alive(record: list[Recorded], timeout_s: float = 30.0) -> list[int]:
    """The recorded processes still running once they had ``timeout_s`` to exit (only a broken stop waits it out)."""
    deadline = time.monotonic() + timeout_s
    while (left := [r.pid for r in record if r.find() is not None]) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[pd.DataFrame, str]:
    """The spec's rows from a ``coopt run`` straight through (its gate open), and its stderr."""
    tmp = tmp_path_factory.mktemp("uninterrupted")
    gate = Gate(tmp / "gate")
    gate.open()
    proc = start_run(tmp, tmp / "out", gate)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    return rows(tmp / "out" / "signals" / "evaluations.parquet"), err


def test_a_local_run_prints_none_of_rays_start_up_notes(uninterrupted):
    _, err = uninterrupted
    assert "Token authentication" not in err and "Started a local Ray" not in err, err


def test_sigint_and_sigterm_stop_coopt_run_in_one_line_and_the_same_command_resumes(uninterrupted, tmp_path):
    out = tmp_path / "out"
    folder, state = out / "signals", out / "signals" / "state.sqlite"
    gate = Gate(tmp_path / "gate")
    # Ctrl-C reaches a terminal's whole foreground job; SIGTERM usually one pid (kill, a scheduler).
    for signum, send in ((signal.SIGINT, os.killpg), (signal.SIGTERM, os.kill)):
        proc = start_run(tmp_path, out, gate)
        before, _ = stored(state)
        held = gate.hold_until(
            lambda: (now := stored(state)[0]) > before and now, step=6, limit=LIMIT, alive=lambda: proc.poll() is None
        )
        record = [Recorded(**p) for p in json.loads((folder / RECORD).read_text())["processes"]]
        send(proc.pid, signum)
        _, err = proc.communicate(timeout=120)  # the gate still shut: the stop must not wait for it
        count, finished = stored(state)
        assert proc.returncode == 128 + signum, err[-3000:]
        assert err.splitlines() == [
            f"coopt: stopped by {signum.name}: {folder} holds {count:,} row{'' if count == 1 else 's'},"
            f" {finished} of {RUNS} runs finished;"
            " the same command resumes it"
        ]
        assert count >= held and finished < RUNS
        assert not alive(record), "the local Ray's processes outlived the stop"
        assert not (folder / RECORD).exists()  # removed by a clean shutdown: nothing left for the next start

    gate.open()
    resumed = start_run(tmp_path, out, gate)
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err[-3000:]
    pd.testing.assert_frame_equal(rows(folder / "evaluations.parquet"), uninterrupted[0])


def test_sigterm_stops_coopt_serve_gracefully_and_a_restart_resumes(uninterrupted, tmp_path):
    gate = Gate(tmp_path / "gate")
    data = tmp_path / "data"
    server = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()  # the gate is a module:Class problem
    try:
        assert server.submit(gated(SPEC, gate)).status_code == 201
        gate.hold_until(
            lambda: server.status("signals")["evaluations"] > 0,
            step=6,
            limit=LIMIT,
            alive=lambda: server.status("signals")["status"] == "running",
        )
        server.process.send_signal(signal.SIGTERM)
        server.process.wait(60)  # the gate still shut: the stop must not wait for it
    finally:
        server.stop()
    assert server.process.returncode == 0
    last = server.log.read_text().splitlines()[-1]
    assert last == "coopt: stopped by SIGTERM; running experiments resume on the next start"
    with closing(sqlite3.connect(data / "signals" / "state.sqlite")) as conn:
        assert conn.execute("SELECT value FROM meta WHERE key = 'status'").fetchone() == ("running",)

    gate.open()
    again = Server(data, "--workers", "2", ALLOW_MODULE_PLUGINS).start()
    try:
        again.wait_status("signals", "finished", timeout_s=300)
        log = rows(again.parquet("signals"))
    finally:
        again.stop()
    assert again.process.returncode == 0
    pd.testing.assert_frame_equal(log, uninterrupted[0])
