"""Cancel stops the trainings that are running: the worker comes free at once, not when the task ends.

A real ``coopt serve`` with one worker runs one long task (CMA-ES, 600
episodes). Its episodes pass a gate (tests/gate.py), so the test cancels it
while it is held a few episodes in, then lets its episodes through one at a
time: "at once" is counted in episodes run after the cancel, not in seconds.
"""

from __future__ import annotations

import time

import pytest

from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS
from tests.gate import Gate, gated
from tests.service_harness import Server, check_ledger, rows, spec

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
    running = Server(tmp_path / "data", "--workers", "1", ALLOW_MODULE_PLUGINS).start()
    yield running
    running.stop()


def busy(server: Server) -> bool:
    return bool(server.http.get("/workers").json()[0]["task_id"])


def test_cancel_frees_the_worker_of_a_long_task_at_its_next_progress_point(server, tmp_path):
    gate = Gate(tmp_path / "gate")
    assert server.submit(gated(LONG, gate)).status_code == 201
    gate.hold_until(lambda: gate.issued() >= 10, step=5, limit=QUANTITY // 2, alive=lambda: True)
    at_cancel = gate.issued()

    assert server.http.post("/experiments/long/cancel").json()["status"] == "cancelled"
    deadline = time.monotonic() + 120  # bounds a broken stop only; the count below is the test
    while busy(server):
        assert time.monotonic() < deadline, f"still busy after {gate.issued() - at_cancel} episodes"
        if gate.waiting():
            gate.let_through(1)  # one more episode; the stop (sent without waiting) ends the task after it
        time.sleep(0.05)
    after = gate.issued() - at_cancel
    gate.open()
    assert after <= QUANTITY // 4, f"the task ran {after} more episodes after cancel, of {QUANTITY - at_cancel} left"

    assert server.submit(NEXT).status_code == 201  # the freed worker takes the next experiment's work
    server.wait_status("next", "finished")
    status = server.status("long")
    log = rows(server.parquet("long"))
    check_ledger(status, log)  # the stopped task's result was dropped: nothing charged, no row
    assert status["status"] == "cancelled" and len(log) == 0 and status["steps_used"] == 0
