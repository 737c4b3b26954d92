"""The REST API against a real ``coopt serve`` (uvicorn on loopback, real Ray, 2 workers).

Where a test needs an experiment still running (cancel, delete, sharing the
workers), its episodes pass a gate (tests/gate.py) the test opens, so the
experiment cannot end first on a fast machine.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS
from tests.gate import Gate, episodes, gated
from tests.service_harness import ROOT, TINY, Server, check_ledger, rows, spec, wait_for


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("service") / "data"
    running = Server(
        data,
        "--workers",
        "2",
        ALLOW_MODULE_PLUGINS,
        "--max-experiments",
        "2",
        "--max-seeds",
        "5",
        "--max-total-steps",
        "10000000",
        "--max-body-bytes",
        "20000",
    ).start()
    yield running
    running.stop()


@pytest.fixture(scope="module")
def finished(server):
    """TINY submitted as YAML, followed over SSE to its end: (status, events)."""
    response = server.http.post(
        "/experiments", content=yaml.safe_dump(TINY), headers={"Content-Type": "application/yaml"}
    )
    assert response.status_code == 201, response.text
    assert response.json()["id"] == "tiny" and response.headers["location"] == "/experiments/tiny"
    events = list(server.events("tiny"))
    return server.status("tiny"), events


def test_submit_then_events_tell_the_whole_run_and_end_with_its_status(finished):
    status, events = finished
    kinds = [kind for kind, _, _ in events]
    assert {"task_started", "progress", "result", "evaluation", "new_best", "run_finished"} <= set(kinds)
    assert kinds[-1] == "status" and events[-1][2]["status"] == "finished"
    assert kinds.count("run_finished") == len(status["runs"]) == 4
    assert kinds.count("evaluation") == status["evaluations"]
    for kind, event_id, _ in events:
        assert (event_id is not None) == (kind in ("evaluation", "new_best", "run_finished", "status"))
    new_bests = [d for k, _, d in events if k == "new_best"]
    assert all(d["quality"] and d["is_new_best"] for d in new_bests)


def test_parquet_download_matches_the_ledger(server, finished):
    status, _ = finished
    log = rows(server.parquet("tiny"))
    assert len(log) == status["evaluations"] == 45
    check_ledger(status, log)
    assert all(run["status"] == "finished" for run in status["runs"])
    assert status["designs"] == (log.phase == "search").sum()


def test_reconnecting_with_last_event_id_replays_only_what_was_missed(server, finished):
    _, events = finished
    durable = [(kind, event_id) for kind, event_id, _ in events if event_id is not None]
    kind, event_id = durable[9]
    replayed = [(k, i) for k, i, _ in server.events("tiny", last_event_id=event_id)]
    assert replayed == durable[10:]


def test_figures_and_summary_of_a_finished_experiment(server, finished):
    figure = server.http.get("/experiments/tiny/figures/best_so_far.png")
    assert figure.status_code == 200 and figure.headers["content-type"] == "image/png"
    assert figure.content.startswith(b"\x89PNG")
    summary = server.http.get("/experiments/tiny/summary").json()
    assert "single_phase @ 1" in summary["markdown"] and summary["status"] == "finished"
    assert {row["configuration"] for row in summary["table"]} >= {"single_phase @ 1", "retrain_every_new_best @ 0.5"}
    unknown = server.http.get("/experiments/tiny/figures/nope.png")
    assert unknown.status_code == 422 and unknown.json()["detail"].startswith("figure: unknown figure 'nope'")


def test_experiments_share_the_workers_and_cancel_leaves_nothing_half_written(server, tmp_path):
    gate = Gate(tmp_path / "gate")
    long = gated(spec("long", total_steps=1_000_000), gate)  # held by the gate: it cannot finish first
    assert server.submit(long).status_code == 201

    def hold_until(reached):
        return gate.hold_until(reached, step=6, limit=episodes(long) // 2, alive=lambda: True)

    hold_until(lambda: server.status("long")["evaluations"] >= 4)
    assert (
        server.submit(spec("short", seeds=[3], strategies=[TINY["strategies"][0]], total_steps=3_000)).status_code
        == 201
    )

    third = server.submit(spec("third"))
    assert third.status_code == 429 and third.json()["detail"].startswith("max_experiments:")

    # the long experiment goes on a little at a time: the short one must get workers meanwhile
    hold_until(lambda: server.status("short")["status"] == "finished")
    assert server.status("long")["status"] == "running"

    so_far = rows(server.parquet("long"))  # while running: the rows committed so far
    assert len(so_far) >= 4 and so_far.task_id.is_unique
    live = server.http.get("/experiments/long/summary")
    assert live.status_code == 200 and live.json()["status"] == "running"
    assert "long" in live.json()["markdown"]

    cancelled = server.http.post("/experiments/long/cancel")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    log = rows(server.parquet("long"))
    status = server.status("long")
    check_ledger(status, log)
    assert len(log) == status["evaluations"] > 0
    assert {run["status"] for run in status["runs"]} <= {"cancelled", "finished"}
    assert list(server.events("long"))[-1][2]["status"] == "cancelled"
    gate.open()  # the tasks that were in flight come back, and are dropped
    wait_for(lambda: not any(w["task_id"] for w in server.http.get("/workers").json()), 60, "the workers to come free")
    assert len(rows(server.parquet("long"))) == len(log) and server.status("long") == status
    assert server.http.post("/experiments/long/cancel").json()["status"] == "cancelled"  # idempotent
    refused = server.http.post("/experiments/short/cancel")
    assert refused.status_code == 409 and refused.json()["detail"].startswith("status:")


def test_delete_refuses_a_running_experiment_and_frees_the_name_of_a_stopped_one(server, tmp_path):
    gate = Gate(tmp_path / "gate")  # shut: the experiment is running when deleted
    again = gated(spec("again", seeds=[3], strategies=[TINY["strategies"][0]], total_steps=3_000), gate)
    assert server.submit(again).status_code == 201
    running = server.http.delete("/experiments/again")
    assert running.status_code == 409, running.text
    assert (
        running.json()["detail"]
        == "status: experiment 'again' is running; cancel it first, only a stopped one can be deleted"
    )
    gate.open()
    server.wait_status("again", "finished")

    deleted = server.http.delete("/experiments/again")
    assert deleted.status_code == 204 and not deleted.content
    assert not (server.data / "again").exists()
    assert server.http.get("/experiments/again").status_code == 404
    assert "again" not in [e["id"] for e in server.http.get("/experiments").json()]
    assert server.http.delete("/experiments/again").status_code == 404

    assert server.submit(again).status_code == 201  # the name is free again, and runs as new
    assert server.wait_status("again", "finished")["evaluations"] > 0


def test_workers_are_listed_with_how_busy_they_are(server, finished):
    workers = server.http.get("/workers").json()
    assert len(workers) == 2
    for worker in workers:
        assert worker["node_id"] and worker["pid"] > 0 and 0.0 < worker["busy_fraction"] <= 1.0
    health = server.http.get("/healthz").json()
    assert health["pool"] == "ready" and health["workers"] == 2


@pytest.mark.parametrize(
    "body, code, field",
    [
        (spec("bad-problem", problem="nope"), 422, "problem:"),
        (
            spec("bad-budget", strategies=[{"name": "single_phase", "budget_per_design": 2}]),
            422,
            "strategies.0.budget_per_design:",
        ),
        (spec("bad-key", wat=1), 422, "wat: unknown field"),
        (spec("many-seeds", seeds=6), 422, "seeds:"),
        (spec("many-seeds-listed", seeds=[1, 2, 3, 4, 5, 6]), 422, "seeds:"),
        (spec("huge", total_steps=10_000_001), 422, "total_steps:"),
        (spec("tiny"), 409, "name:"),
        (spec("big-body", problem_params={"quantity": 6, "length": 100, "padding": "x" * 30_000}), 413, "body:"),
    ],
)
def test_bad_submissions_are_4xx_naming_the_field(server, finished, body, code, field):
    response = server.submit(body)
    assert response.status_code == code, response.text
    assert response.json()["detail"].startswith(field)
    assert not (server.data / body["name"]).exists() or body["name"] == "tiny"


@pytest.mark.parametrize(
    "text, field",
    [
        ("name: x\nproblem: rem2d\ntotal_steps: [\n", "spec: not valid YAML"),
        ("- just\n- a list\n", "spec: must be a mapping"),
        ("name: &a x\nproblem: *a\n", "spec: YAML anchors and aliases"),
    ],
)
def test_malformed_yaml_is_a_422_naming_the_spec(server, text, field):
    response = server.http.post("/experiments", content=text, headers={"Content-Type": "application/yaml"})
    assert response.status_code == 422 and response.json()["detail"].startswith(field)


@pytest.mark.parametrize(
    "method, path",
    [
        ("GET", "/experiments/nope"),
        ("GET", "/experiments/nope/events"),
        ("POST", "/experiments/nope/cancel"),
        ("DELETE", "/experiments/nope"),
        ("GET", "/experiments/nope/evaluations.parquet"),
        ("GET", "/experiments/nope/figures/best_so_far.png"),
        ("GET", "/experiments/nope/summary"),
    ],
)
def test_unknown_experiments_are_404(server, method, path):
    response = server.http.request(method, path)
    assert response.status_code == 404 and response.json()["detail"].startswith("id:")


def coopt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "coopt.services.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=180
    )


def test_cli_submit_waits_with_a_progress_bar_and_status_reports(server, tmp_path):
    path = tmp_path / "cli.yaml"
    path.write_text(yaml.safe_dump(spec("cli", seeds=[1], total_steps=3_000)))
    done = coopt("submit", str(path), "--url", server.url, "--wait")
    assert done.returncode == 0, done.stderr
    assert "submitted cli" in done.stdout and "finished" in done.stdout
    assert "step" in done.stderr  # tqdm's bar
    listed = coopt("status", "--url", server.url)
    assert listed.returncode == 0 and "cli" in listed.stdout and "tiny" in listed.stdout
    one = coopt("status", "cli", "--url", server.url)
    assert one.returncode == 0 and "single_phase-1-s1" in one.stdout
    again = coopt("submit", str(path), "--url", server.url)
    assert again.returncode == 2 and "name: experiment 'cli' already exists" in again.stderr


def test_a_non_loopback_server_needs_the_token_for_changes(tmp_path):
    refused = coopt("serve", "--host", "0.0.0.0", "--data", str(tmp_path / "none"))
    assert refused.returncode == 2 and "--host:" in refused.stderr and "COOPT_TOKEN" in refused.stderr
    guarded = Server(tmp_path / "data", host="0.0.0.0", env={"COOPT_TOKEN": "s3cret"}).start()
    try:
        for method, path in (("POST", "/experiments"), ("POST", "/experiments/x/cancel"), ("DELETE", "/experiments/x")):
            for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": "s3cret"}):
                response = guarded.http.request(method, path, json=spec("x"), headers=headers)
                assert response.status_code == 401, (method, path, headers)
                assert response.json()["detail"].startswith("authorization:")
        authorised = guarded.submit(spec("x", problem="nope"), Authorization="Bearer s3cret")
        assert authorised.status_code == 422  # past the door, refused for the spec
        assert guarded.http.get("/healthz").status_code == 200
        assert guarded.http.get("/experiments").json() == []
    finally:
        guarded.stop()
