"""The step ledger: every step a task may consume is reserved before dispatch
and settled from its result, per run and per phase, in SQLite.

The ledger refuses any reservation that would take a run past its total, so
the total holds even if a scheduler were wrong. Reservations and settlements
are keyed by task id, which makes both idempotent: a task re-run after a
worker or coordinator died is counted once.

Methods run on the caller's connection and do not commit; the caller groups a
settlement with the evaluation row it pays for in one transaction, which is
what keeps "ledger == sum of steps in the log" true at every instant.

Each run keeps ``charged`` = its settled steps + its unsettled reservations,
updated in the same statements as the ledger rows, so checking a reservation
against the total costs the same on a run's first task and on its
ten-thousandth (summing the run's ledger rows each time made the check grow
with the run). ``balance`` still sums the rows, per phase.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

SCHEMA = """
CREATE TABLE IF NOT EXISTS run_budget (
    run_id TEXT PRIMARY KEY,
    total_steps INTEGER NOT NULL CHECK (total_steps > 0),
    charged INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS ledger (
    task_id TEXT PRIMARY KEY,
    run_id TEXT NOT NULL REFERENCES run_budget(run_id),
    phase TEXT NOT NULL CHECK (phase IN ('search', 'retrain')),
    reserved INTEGER NOT NULL CHECK (reserved >= 0),
    used INTEGER CHECK (used IS NULL OR (used >= 0 AND used <= reserved))
);
CREATE INDEX IF NOT EXISTS ledger_run ON ledger(run_id);
"""


class LedgerError(RuntimeError):
    """A reservation or settlement that would break the ledger's invariants."""


@dataclass(frozen=True)
class Balance:
    """A run's budget: used (settled) and reserved (in flight) steps, by phase."""

    total: int
    used: dict[str, int]
    reserved: dict[str, int]

    @property
    def used_total(self) -> int:
        return sum(self.used.values())

    @property
    def reserved_total(self) -> int:
        return sum(self.reserved.values())

    @property
    def remaining(self) -> int:
        return self.total - self.used_total - self.reserved_total


class StepLedger:
    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn
        conn.executescript(SCHEMA)
        if "charged" not in {row[1] for row in conn.execute("PRAGMA table_info(run_budget)")}:
            # a file written before runs kept their charge: add it, computed from the rows
            with conn:
                conn.execute("ALTER TABLE run_budget ADD COLUMN charged INTEGER NOT NULL DEFAULT 0")
                conn.execute(
                    "UPDATE run_budget SET charged = (SELECT COALESCE(SUM(COALESCE(used, reserved)), 0)"
                    " FROM ledger WHERE ledger.run_id = run_budget.run_id)"
                )

    def open_run(self, run_id: str, total_steps: int) -> None:
        self.conn.execute("INSERT OR IGNORE INTO run_budget(run_id, total_steps) VALUES (?, ?)", (run_id, total_steps))

    def reserve(self, run_id: str, task_id: str, phase: str, steps: int) -> None:
        """Hold ``steps`` for a task; a task already reserved keeps its reservation."""
        row = self.conn.execute("SELECT run_id, reserved FROM ledger WHERE task_id = ?", (task_id,)).fetchone()
        if row is not None:
            if row != (run_id, steps):
                raise LedgerError(f"task {task_id} is already reserved as {row}, not {(run_id, steps)}")
            return
        if steps < 0:
            raise LedgerError(f"task {task_id}: cannot reserve {steps} steps")
        charged = self.conn.execute(
            "UPDATE run_budget SET charged = charged + ? WHERE run_id = ? AND charged + ? <= total_steps",
            (steps, run_id, steps),
        )
        if charged.rowcount == 0:
            self.balance(run_id)  # raises for an unknown run
            raise LedgerError(f"task {task_id}: {steps} steps exceed what remains of run {run_id}")
        try:
            self.conn.execute(
                "INSERT INTO ledger(task_id, run_id, phase, reserved, used) VALUES (?, ?, ?, ?, NULL)",
                (task_id, run_id, phase, steps),
            )
        except sqlite3.Error:  # e.g. an unknown phase: take the charge back, also outside a transaction
            self.conn.execute("UPDATE run_budget SET charged = charged - ? WHERE run_id = ?", (steps, run_id))
            raise

    def settle(self, task_id: str, used: int) -> None:
        """Charge what the task used; the rest of its reservation goes back to the run."""
        row = self.conn.execute("SELECT run_id, reserved, used FROM ledger WHERE task_id = ?", (task_id,)).fetchone()
        if row is None:
            raise LedgerError(f"task {task_id} was never reserved")
        run_id, reserved, already = row
        if already is not None:
            if already != used:
                raise LedgerError(f"task {task_id} was settled at {already}, not {used}")
            return
        if not 0 <= used <= reserved:
            raise LedgerError(f"task {task_id} used {used} steps of a {reserved}-step reservation")
        self.conn.execute("UPDATE ledger SET used = ? WHERE task_id = ?", (used, task_id))
        self.conn.execute("UPDATE run_budget SET charged = charged - ? WHERE run_id = ?", (reserved - used, run_id))

    def release(self, task_id: str) -> None:
        """Drop an unsettled reservation (a task that will never run)."""
        row = self.conn.execute(
            "SELECT run_id, reserved FROM ledger WHERE task_id = ? AND used IS NULL", (task_id,)
        ).fetchone()
        if row is not None:
            self.conn.execute("DELETE FROM ledger WHERE task_id = ?", (task_id,))
            self.conn.execute("UPDATE run_budget SET charged = charged - ? WHERE run_id = ?", (row[1], row[0]))

    def balance(self, run_id: str) -> Balance:
        row = self.conn.execute("SELECT total_steps FROM run_budget WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            raise LedgerError(f"unknown run {run_id}")
        used = {"search": 0, "retrain": 0}
        reserved = {"search": 0, "retrain": 0}
        for phase, settled, held in self.conn.execute(
            "SELECT phase, COALESCE(SUM(used), 0),"
            " COALESCE(SUM(CASE WHEN used IS NULL THEN reserved ELSE 0 END), 0)"
            " FROM ledger WHERE run_id = ? GROUP BY phase",
            (run_id,),
        ):
            used[phase] = settled
            reserved[phase] = held
        return Balance(row[0], used, reserved)
