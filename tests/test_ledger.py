"""The step ledger on a real SQLite file: reserve -> settle, never past the total."""

from __future__ import annotations

import sqlite3

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopt.services.storage.ledger import LedgerError, StepLedger

operations = st.lists(
    st.tuples(st.sampled_from(["reserve", "settle", "release"]), st.integers(0, 30), st.integers(0, 400)),
    max_size=60,
)


@settings(max_examples=60, deadline=None)
@given(total=st.integers(1, 2000), ops=operations)
def test_reserve_settle_release_never_exceed_the_total(tmp_path_factory, total, ops):
    conn = sqlite3.connect(tmp_path_factory.mktemp("ledger") / "state.sqlite", isolation_level=None)
    ledger = StepLedger(conn)
    ledger.open_run("r", total)
    logged = {}  # what an evaluation log would hold: task -> steps
    for op, task, steps in ops:
        task_id = f"t{task}"
        try:
            if op == "reserve":
                ledger.reserve("r", task_id, "search" if task % 2 else "retrain", steps)
            elif op == "settle":
                ledger.settle(task_id, steps)
                logged[task_id] = steps
            else:
                ledger.release(task_id)
        except LedgerError:
            pass
        balance = ledger.balance("r")
        assert 0 <= balance.used_total + balance.reserved_total <= total
        assert balance.used_total == sum(logged.values())
        charged = conn.execute("SELECT charged FROM run_budget WHERE run_id = 'r'").fetchone()[0]
        assert charged == balance.used_total + balance.reserved_total  # the running charge is the rows' sum


def test_a_reservation_past_the_total_is_refused(tmp_path):
    ledger = StepLedger(sqlite3.connect(tmp_path / "s.sqlite", isolation_level=None))
    ledger.open_run("r", 100)
    ledger.reserve("r", "a", "search", 60)
    with pytest.raises(LedgerError, match="exceed"):
        ledger.reserve("r", "b", "search", 41)
    ledger.settle("a", 50)  # 10 steps go back to the run
    ledger.reserve("r", "b", "retrain", 50)
    balance = ledger.balance("r")
    assert balance.used == {"search": 50, "retrain": 0}
    assert balance.reserved == {"search": 0, "retrain": 50}
    assert balance.remaining == 0


def test_reserve_and_settle_are_idempotent_by_task_id(tmp_path):
    ledger = StepLedger(sqlite3.connect(tmp_path / "s.sqlite", isolation_level=None))
    ledger.open_run("r", 100)
    ledger.reserve("r", "a", "search", 60)
    ledger.reserve("r", "a", "search", 60)  # a re-run of the same task
    ledger.settle("a", 60)
    ledger.settle("a", 60)
    assert ledger.balance("r").used_total == 60
    with pytest.raises(LedgerError, match="settled at 60"):
        ledger.settle("a", 59)
    ledger.reserve("r", "b", "search", 10)
    with pytest.raises(LedgerError, match="used 11 steps of a 10-step reservation"):
        ledger.settle("b", 11)


def test_a_ledger_written_before_the_running_charge_gets_it_from_its_rows(tmp_path):
    conn = sqlite3.connect(tmp_path / "s.sqlite", isolation_level=None)
    conn.executescript(
        "CREATE TABLE run_budget (run_id TEXT PRIMARY KEY, total_steps INTEGER NOT NULL);"
        "CREATE TABLE ledger (task_id TEXT PRIMARY KEY, run_id TEXT NOT NULL, phase TEXT NOT NULL,"
        " reserved INTEGER NOT NULL, used INTEGER);"
        "INSERT INTO run_budget VALUES ('r', 100);"
        "INSERT INTO ledger VALUES ('a', 'r', 'search', 40, 30), ('b', 'r', 'search', 50, NULL);"
    )
    ledger = StepLedger(conn)
    assert conn.execute("SELECT charged FROM run_budget").fetchone()[0] == 80
    with pytest.raises(LedgerError, match="exceed"):
        ledger.reserve("r", "c", "search", 21)
    ledger.reserve("r", "c", "search", 20)
