"""coopt outlives its Ray: a local Ray killed by PID mid-run is replaced, a lost cluster ends the run in one line.

``coopt run`` runs as its own process, as a user runs it; its Ray's processes
are killed by PID (as the OOM killer would), never with ``ray stop``. The
finished run's rows must equal an uninterrupted run's (timing columns aside),
and Ray's ``[state-dump]`` tables (the tail of ``raylet.out`` Ray's driver
prints when a raylet dies) must not reach the run's output. The run's episodes
pass a gate (tests/gate.py): each kill lands while the gate holds the run, a
third of the way in, with tasks in flight, whatever the machine's speed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import psutil
import pytest
import yaml

from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import validate
from coopt.services.storage.store import stored_summary
from coopt.workers.local_cluster import LocalCluster
from tests.gate import Gate, episodes, gated
from tests.service_harness import ROOT, rows, spec

SPEC = spec("raydeath", seeds=[1], total_steps=12_000)  # 2 runs, ~22 rows


@pytest.fixture(scope="module")
def uninterrupted(ray_session, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    gate = Gate(out / "gate")
    gate.open()
    return rows(run_experiment(validate(gated(SPEC, gate)), out, workers=1, progress=False) / "evaluations.parquet")


def start_run(out, *args: str, env: dict[str, str] | None = None) -> tuple[subprocess.Popen, Gate]:
    """``coopt run`` in a session of its own, its output in ``out/run.log``, its episodes passing the gate."""
    gate = Gate(out / "gate")
    path = out / "spec.yaml"
    path.write_text(yaml.safe_dump(gated(SPEC, gate)))
    log = open(out / "run.log", "ab")
    return subprocess.Popen(
        [sys.executable, "-m", "coopt.services.cli", "run", str(path), "--out", str(out), "--quiet", *args],
        cwd=ROOT,
        env=env or {**os.environ, "RAY_AUTH_MODE": "disabled"},
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    ), gate


def committed(out) -> int:
    held = stored_summary(out / SPEC["name"] / "state.sqlite")
    return 0 if held is None else held.rows  # none before the store and its tables exist


def hold_at_rows(out, proc, gate: Gate, count: int) -> None:
    """Let the run go until ``count`` rows are committed, then hold it there (tasks in flight, waiting)."""
    gate.hold_until(
        lambda: committed(out) >= count, step=6, limit=episodes(SPEC) // 2, alive=lambda: proc.poll() is None
    )


def end(proc) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # whatever Ray left in the run's session
    except ProcessLookupError:
        pass


@pytest.mark.parametrize("victims", ["raylet", "all of Ray"])
def test_a_local_ray_killed_mid_run_is_replaced_and_the_rows_equal_an_uninterrupted_run(
    uninterrupted, tmp_path, victims
):
    proc, gate = start_run(tmp_path, "--workers", "2")
    try:
        hold_at_rows(tmp_path, proc, gate, len(uninterrupted) // 3)
        ray_processes = psutil.Process(proc.pid).children(recursive=True)
        raylet = [p for p in ray_processes if p.name() == "raylet"]
        assert len(raylet) == 1
        for victim in raylet if victims == "raylet" else ray_processes:
            victim.send_signal(signal.SIGKILL)
        assert committed(tmp_path) < len(uninterrupted)
        gate.open()
        assert proc.wait(timeout=600) == 0, (tmp_path / "run.log").read_text()[-3000:]
    finally:
        end(proc)
    output = (tmp_path / "run.log").read_text()
    pd.testing.assert_frame_equal(rows(tmp_path / SPEC["name"] / "evaluations.parquet"), uninterrupted)
    assert "the local Ray died; starting a new one" in output
    assert "[state-dump]" not in output and "Traceback" not in output
    # the dead Ray's leftovers (its agents outlive the raylet) were ended with it
    assert not [p for p in ray_processes if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


def test_a_lost_cluster_ends_the_run_in_one_line_and_the_same_command_resumes_it(uninterrupted, tmp_path):
    with LocalCluster(head_cpus=2) as cluster:
        proc, gate = start_run(tmp_path, "--ray-address", cluster.address, env=cluster.env)
        try:
            hold_at_rows(tmp_path, proc, gate, len(uninterrupted) // 3)
            cluster.stop()
            lost = time.monotonic()
            code = proc.wait(timeout=90)
            took = time.monotonic() - lost
        finally:
            end(proc)
    output = (tmp_path / "run.log").read_text()
    assert code == 3 and took < 60, output[-3000:]
    last = [line for line in output.splitlines() if line.strip()][-1]
    assert last.startswith(f"coopt: error: --ray-address {cluster.address}: the Ray cluster stopped answering")
    assert "run the same command again" in last and "Traceback" not in output
    assert committed(tmp_path) < len(uninterrupted)

    gate.open()
    with LocalCluster(head_cpus=2) as cluster:  # the cluster is back (at a new address here)
        proc, _ = start_run(tmp_path, "--ray-address", cluster.address, env=cluster.env)
        try:
            assert proc.wait(timeout=600) == 0, (tmp_path / "run.log").read_text()[-3000:]
        finally:
            end(proc)
    pd.testing.assert_frame_equal(rows(tmp_path / SPEC["name"] / "evaluations.parquet"), uninterrupted)
