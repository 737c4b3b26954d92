"""Cancel stops the trainings that are running: the worker comes free at once, not when the task ends.

A real ``coopt serve`` with one worker runs one long task (CMA-ES, about
255,000 steps); its speed is measured from the task's own progress events
while it runs, so "at once" is judged against what the task still had to do
on this machine now, with a wide margin, not against a fixed time.
"""

from __future__ import annotations

import threading
import time

import pytest

from tests.service_harness import Server, check_ledger, rows, spec, wait_for

QUANTITY, LENGTH = 600, 424
ALLOWANCE = QUANTITY * (LENGTH + 1)  # gym-rem 2D charges length + 1 per episode
LONG = spec(
    "long",
    seeds=[1],
    strategies=[{"name": "single_phase", "budget_per_design": 1.0}],
    total_steps=2 * ALLOWANCE,
    problem_params={"quantity": QUANTITY, "length": LENGTH},
)
NEXT = spec("next", seeds=[1], strategies=[{"name": "single_phase", "budget_per_design": 1.0}], total_steps=1_500)


@pytest.fixture
def server(tmp_path):
    running = Server(tmp_path / "data", "--workers", "1").start()
    yield running
    running.stop()


def test_cancel_frees_the_worker_of_a_long_task_at_its_next_progress_point(server):
    progress: list[tuple[float, int]] = []

    def follow() -> None:
        for kind, _, data in server.events("long"):
            if kind == "progress":
                progress.append((time.monotonic(), data["steps"]))

    assert server.submit(LONG).status_code == 201
    follower = threading.Thread(target=follow, daemon=True)
    follower.start()
    wait_for(lambda: len(progress) >= 4, 120, "the long task's progress")
    (t0, s0), (t1, s1) = progress[0], progress[-1]
    left_s = (ALLOWANCE - s1) / ((s1 - s0) / (t1 - t0))  # what the task would still take, at its own pace

    cancelled_at = time.monotonic()
    assert server.http.post("/experiments/long/cancel").json()["status"] == "cancelled"
    wait_for(lambda: not server.http.get("/workers").json()[0]["task_id"], 120, "the worker to come free")
    freed_s = time.monotonic() - cancelled_at
    assert freed_s < left_s / 4, f"freed after {freed_s:.1f} s; the task had {left_s:.0f} s left"

    assert server.submit(NEXT).status_code == 201  # the freed worker takes the next experiment's work
    server.wait_status("next", "finished", timeout_s=90)
    status = server.status("long")
    log = rows(server.parquet("long"))
    check_ledger(status, log)  # the stopped task's result was dropped: nothing charged, no row
    assert status["status"] == "cancelled" and len(log) == 0 and status["steps_used"] == 0
    follower.join(10)
