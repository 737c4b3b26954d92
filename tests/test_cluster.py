"""coopt on a real multi-node Ray cluster on this machine (``ray start`` head + a second node).

The coordinator runs as its own process (``coopt run --ray-address``), as on a
real cluster; the second node's processes are killed by PID mid-run. The run's
episodes pass a gate (tests/gate.py), so each moment the test needs (the head
working alone, the new node holding a task) is one the run waits at, whatever
the machine's speed.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import time
from contextlib import closing

import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from coopt.services.storage.evaluation_log import TIMING_COLUMNS
from coopt.services.storage.store import evaluation_rows, open_read_only
from coopt.workers.local_cluster import LocalCluster
from tests.gate import Gate, episodes, gated

SPEC = {
    "name": "cluster",
    "problem": "rem2d",
    "total_steps": 120_000,
    "seeds": [1, 2],
    "strategies": [
        {"name": "single_phase", "budget_per_design": 1.0},
        {"name": "retrain_every_new_best", "budget_per_design": 0.5},
    ],
    # pymunk: the cluster path is under test, not the physics, and it is 4x faster than Box2D
    "problem_params": {"quantity": 12, "length": 200, "engine": "pymunk"},
    "search_params": {"population": 6},
}


def start_run(address: str, tmp_path, env: dict[str, str], gate: Gate):
    """``coopt run --ray-address`` as its own process, with ``env`` (the cluster's token), its episodes
    passing ``gate``."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(gated(SPEC, gate)))
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coopt.services.cli",
            "run",
            str(spec),
            "--out",
            str(tmp_path),
            "--ray-address",
            address,
            "--quiet",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc) -> None:
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]


def node_ids(state) -> set[str]:
    """The nodes the committed rows ran on, read beside the run's writer."""
    try:
        with closing(open_read_only(state)) as conn:
            return {row["node_id"] for row in evaluation_rows(conn, ["node_id"])}
    except sqlite3.OperationalError:  # no store, or no tables in it yet
        return set()


def log_rows(folder):
    return pq.read_table(folder / "evaluations.parquet").to_pandas()


@pytest.fixture(scope="module")
def two_node_run(tmp_path_factory):
    """The spec on a head and a second node, uninterrupted."""
    tmp = tmp_path_factory.mktemp("two-nodes")
    gate = Gate(tmp / "gate")
    gate.open()
    with LocalCluster() as cluster:
        cluster.add_node()
        cluster.wait_for_cpus(2)
        finish(start_run(cluster.address, tmp, cluster.env, gate))
    return log_rows(tmp / "cluster")


def test_rows_come_from_both_nodes(two_node_run):
    assert two_node_run.node_id.nunique() == 2


def test_a_node_that_joins_takes_work_and_a_node_that_dies_loses_nothing(two_node_run, tmp_path):
    state = tmp_path / "cluster" / "state.sqlite"
    gate = Gate(tmp_path / "gate")
    with LocalCluster() as cluster:
        proc = start_run(cluster.address, tmp_path, cluster.env, gate)
        try:

            def hold_until(reached, step=12):
                return gate.hold_until(reached, step=step, limit=episodes(SPEC) // 2, alive=lambda: proc.poll() is None)

            (head,) = hold_until(lambda: node_ids(state))  # the head node works alone
            second = cluster.add_node()
            # held still until the new node's first task waits at the gate (however long it takes to start) ...
            (joined,) = hold_until(lambda: {t.node_id for t in gate.waiting()} - {head}, step=0)
            hold_until(lambda: joined in node_ids(state))  # ... then its task ends in a row ...
            hold_until(lambda: any(t.node_id == joined for t in gate.waiting()))  # ... and it holds another
            second.kill()
        finally:
            gate.open()
        finish(proc)
    frame = log_rows(tmp_path / "cluster")
    assert frame.task_id.is_unique
    conn = sqlite3.connect(state)
    for run_id, group in frame.groupby("run_id"):
        used = conn.execute("SELECT SUM(used) FROM ledger WHERE run_id = ?", (run_id,)).fetchone()[0]
        assert used == group.steps.sum() == group.steps_total.iloc[-1] <= SPEC["total_steps"]
    assert conn.execute("SELECT COUNT(*) FROM ledger WHERE used IS NULL").fetchone()[0] == 0
    columns = [c for c in frame.columns if c not in TIMING_COLUMNS]
    pd.testing.assert_frame_equal(frame[columns], two_node_run[columns])


@pytest.mark.parametrize("token", ["wrong", None])
def test_a_wrong_or_missing_token_is_one_line_naming_ray_auth_token_within_30_s(tmp_path, token):
    with LocalCluster() as cluster:
        env = {k: v for k, v in cluster.env.items() if k not in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
        if token is not None:
            env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=token)
        started = time.monotonic()
        proc = start_run(cluster.address, tmp_path, env, Gate(tmp_path / "gate"))
        out, err = proc.communicate(timeout=60)
    assert time.monotonic() - started < 30
    assert proc.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines[-1].startswith("coopt: error: --ray-address") and "RAY_AUTH_TOKEN" in lines[-1]
    assert "Traceback" not in err
    assert not (tmp_path / "cluster").exists()
