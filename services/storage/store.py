"""An experiment's state in one SQLite file (WAL): spec, runs, ledger, results, evaluations.

Everything is written before it is acted on: a reservation before dispatch,
a raw result before anything it decides is announced or dispatched, and an
evaluation row together with the ledger settlement that pays for it (the
engine groups a batch of these in one transaction, see :mod:`coopt.services.experiment.engine`). Restarting from this file replays the
runs exactly (see :mod:`coopt.services.experiment.engine`). Opening a store makes this process
its one writer until it is closed (see :mod:`coopt.services.storage.writer_lock`).
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pyarrow as pa
import pyarrow.parquet as pq

from coopt.services.storage.evaluation_log import COLUMNS, SCHEMA
from coopt.services.storage.ledger import Balance, StepLedger
from coopt.services.storage.writer_lock import WriterLock
from coopt.strategies.budget import counts_for_quality
from coopt.strategies.tasks import RETRAIN, SEARCH
from coopt.workers.protocol import Result

T = TypeVar("T")

STORE_NAME = "state.sqlite"  # an experiment's store in its folder, as coopt run and coopt serve keep it

_SQL_TYPES = {pa.string(): "TEXT", pa.int64(): "INTEGER", pa.float64(): "REAL", pa.bool_(): "INTEGER"}

TABLES = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY, idx INTEGER NOT NULL, status TEXT NOT NULL DEFAULT 'pending'
);
CREATE TABLE IF NOT EXISTS results (
    task_id TEXT PRIMARY KEY, run_id TEXT NOT NULL, payload TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS evaluations (
    run_idx INTEGER NOT NULL, seq INTEGER NOT NULL,
    {", ".join(f"{f.name} {_SQL_TYPES[f.type]}" for f in SCHEMA)},
    PRIMARY KEY (run_idx, seq), UNIQUE (task_id)
);
"""

_INSERT_EVALUATION = (
    f"INSERT INTO evaluations(run_idx, seq, {', '.join(COLUMNS)}) VALUES ({', '.join('?' * (len(COLUMNS) + 2))})"
)


@dataclass(frozen=True)
class RunSummary:
    """Where one run stands: its ledger, what it evaluated, and its best fitness per phase."""

    run_id: str
    index: int
    status: str
    balance: Balance
    evaluations: int
    designs: int
    best: dict[str, float | None]


@dataclass(frozen=True)
class StoredSummary:
    """What a store holds, counted: its committed rows, and its runs, finished and in all."""

    rows: int
    finished_runs: int
    runs: int


def stored_summary(path: Path) -> StoredSummary | None:
    """What the store at ``path`` holds, read from any process, while its writer runs or after it
    has gone, without its lock; None without a store (no file, or no tables in it yet)."""
    held = _read_existing(path, lambda conn: (_row_counts(conn), _runs(conn)))
    if held is None:
        return None
    counts, runs = held
    finished = sum(status == "finished" for _, _, status in runs)
    return StoredSummary(sum(rows for rows, _ in counts.values()), finished, len(runs))


def stored_spec(path: Path) -> str | None:
    """The spec (JSON) the store at ``path`` holds, read as :func:`stored_summary` reads; None
    without a store or without a spec in it."""
    row = _read_existing(path, lambda conn: conn.execute("SELECT value FROM meta WHERE key = 'spec'").fetchone())
    return None if row is None else row[0]


def _read_existing(path: Path, read: Callable[[sqlite3.Connection], T]) -> T | None:
    """``read`` of the store at ``path``, without its lock; None without a store (no file, or no tables
    in it yet). Opened read-write, never created: a read-only reader that closes last leaves the
    WAL's files behind (it may not remove them)."""
    try:
        with closing(sqlite3.connect(f"file:{Path(path)}?mode=rw", uri=True)) as conn:
            return read(conn)
    except sqlite3.Error:
        return None


def _row_counts(conn: sqlite3.Connection) -> dict[str, tuple[int, int]]:
    """Per run: its committed rows, and how many of them are designs evaluated (search rows)."""
    query = "SELECT run_id, COUNT(*), SUM(phase = 'search') FROM evaluations GROUP BY run_id"
    return {run_id: (rows, designs) for run_id, rows, designs in conn.execute(query)}


def _runs(conn: sqlite3.Connection) -> list[tuple[str, int, str]]:
    """Every run's id, index and status, in run order."""
    return conn.execute("SELECT run_id, idx, status FROM runs ORDER BY idx").fetchall()


def _finite(fitness: float | None) -> float | None:
    """A best fitness as the status shows it: None for none, or for an infinite one (JSON has no infinity)."""
    return fitness if fitness is not None and math.isfinite(fitness) else None


def open_read_only(path: Path) -> sqlite3.Connection:
    """A reader beside the writer (WAL lets it see every committed row, never a half-written one)."""
    return sqlite3.connect(f"file:{Path(path)}?mode=ro", uri=True)


def evaluations_table(conn: sqlite3.Connection) -> pa.Table:
    """All rows in canonical order (run order, then commit order), with the log schema."""
    cursor = conn.execute(f"SELECT {', '.join(COLUMNS)} FROM evaluations ORDER BY run_idx, seq")
    rows = cursor.fetchall()
    columns = {name: [r[i] for r in rows] for i, name in enumerate(COLUMNS)}
    for f in SCHEMA:
        if f.type == pa.bool_():
            columns[f.name] = [bool(v) for v in columns[f.name]]
    return pa.table(columns, schema=SCHEMA)


def evaluation_rows(conn: sqlite3.Connection, columns: list[str]) -> list[dict[str, Any]]:
    """Chosen columns of every row, in canonical order, as dicts (the engine's row shape)."""
    cursor = conn.execute(f"SELECT {', '.join(columns)} FROM evaluations ORDER BY run_idx, seq")
    bools = {f.name for f in SCHEMA if f.type == pa.bool_()}
    return [{c: bool(v) if c in bools else v for c, v in zip(columns, row)} for row in cursor]


def writer_lock(path: Path) -> WriterLock:
    """Be the one writer of the store at ``path`` (:class:`FolderLocked` if another process is)."""
    path = Path(path)
    return WriterLock(path.with_name(path.name + ".lock"), f"{path.parent}: another process is writing this experiment")


class ExperimentStore:
    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = writer_lock(self.path)
        self.conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=NORMAL")
        self.conn.executescript(TABLES)
        self._add_new_columns()
        self.ledger = StepLedger(self.conn)
        self._depth = 0  # open transaction() blocks

    @contextmanager
    def transaction(self) -> Iterator[None]:
        """One SQLite transaction: all of it is written, or none. A block inside another
        joins the outer one, so a raw result and the rows it lets commit are written in
        one commit (a commit is most of what storing a row costs)."""
        if self._depth:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
            return
        self._depth = 1
        self.conn.execute("BEGIN")
        try:
            yield
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        else:
            self.conn.execute("COMMIT")
        finally:
            self._depth = 0

    def _add_new_columns(self) -> None:
        """A file written before a log column existed gets it (empty), so it still resumes."""
        present = {row[1] for row in self.conn.execute("PRAGMA table_info(evaluations)")}
        for f in SCHEMA:
            if f.name not in present:
                self.conn.execute(f"ALTER TABLE evaluations ADD COLUMN {f.name} {_SQL_TYPES[f.type]}")

    def close(self) -> None:
        self.conn.close()
        self._lock.release()

    # ---- experiment and runs -------------------------------------------------------

    def get_meta(self, key: str) -> str | None:
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return row[0] if row else None

    def set_meta(self, key: str, value: str) -> None:
        self.conn.execute("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, value))

    def open_run(self, run_id: str, index: int, total_steps: int) -> None:
        with self.transaction():
            self.conn.execute("INSERT OR IGNORE INTO runs(run_id, idx) VALUES (?, ?)", (run_id, index))
            self.ledger.open_run(run_id, total_steps)

    def set_run_status(self, run_id: str, status: str) -> None:
        self.conn.execute("UPDATE runs SET status = ? WHERE run_id = ?", (status, run_id))

    def run_status(self, run_id: str) -> str:
        return self.conn.execute("SELECT status FROM runs WHERE run_id = ?", (run_id,)).fetchone()[0]

    # ---- tasks ---------------------------------------------------------------------

    def reserve(self, run_id: str, task_id: str, phase: str, steps: int) -> None:
        with self.transaction():
            self.ledger.reserve(run_id, task_id, phase, steps)

    def save_result(self, run_id: str, result: Result) -> None:
        self.conn.execute(
            "INSERT OR IGNORE INTO results(task_id, run_id, payload) VALUES (?, ?, ?)",
            (result.task_id, run_id, json.dumps(result.to_dict())),
        )

    def results(self) -> dict[str, Result]:
        return {
            task_id: Result.from_dict(json.loads(payload))
            for task_id, payload in self.conn.execute("SELECT task_id, payload FROM results")
        }

    def committed_task_ids(self) -> set[str]:
        return {row[0] for row in self.conn.execute("SELECT task_id FROM evaluations")}

    def commit_evaluation(self, run_idx: int, seq: int, row: dict[str, Any]) -> None:
        """Write an evaluation row and settle its task in one transaction."""
        with self.transaction():
            self.conn.execute(_INSERT_EVALUATION, (run_idx, seq, *(row[c] for c in COLUMNS)))
            self.ledger.settle(row["task_id"], row["steps"])

    def balance(self, run_id: str) -> Balance:
        return self.ledger.balance(run_id)

    def release_unsettled(self) -> None:
        """Drop every reservation no row pays for (a stopped experiment's in-flight tasks)."""
        with self.transaction():
            task_ids = [row[0] for row in self.conn.execute("SELECT task_id FROM ledger WHERE used IS NULL")]
            for task_id in task_ids:
                self.ledger.release(task_id)

    def run_summaries(self) -> list[RunSummary]:
        """Every run's standing, read from the committed rows and the ledger."""
        counts = _row_counts(self.conn)
        best: dict[str, dict[str, float]] = {}
        for run_id, phase, rung_budget, fitness in self.conn.execute(
            "SELECT run_id, phase, rung_budget, MAX(fitness) FROM evaluations GROUP BY run_id, phase, rung_budget"
        ):
            if fitness is not None and counts_for_quality(phase, rung_budget):
                phases = best.setdefault(run_id, {})
                phases[phase] = max(fitness, phases.get(phase, fitness))
        summaries = []
        for run_id, index, status in _runs(self.conn):
            evaluations, designs = counts.get(run_id, (0, 0))
            phases = best.get(run_id, {})
            summaries.append(
                RunSummary(
                    run_id=run_id,
                    index=index,
                    status=status,
                    balance=self.balance(run_id),
                    evaluations=evaluations,
                    designs=designs,
                    best={phase: _finite(phases.get(phase)) for phase in (SEARCH, RETRAIN)},
                )
            )
        return summaries

    def evaluation_count(self, run_id: str) -> int:
        return self.conn.execute("SELECT COUNT(*) FROM evaluations WHERE run_id = ?", (run_id,)).fetchone()[0]

    # ---- export --------------------------------------------------------------------

    def evaluations_table(self) -> pa.Table:
        return evaluations_table(self.conn)

    def export_parquet(self, path: Path) -> None:
        write_parquet(self.evaluations_table(), path)


def write_parquet(table: pa.Table, path: Path) -> None:
    """Write a log atomically, so readers never see a half-written file."""
    path = Path(path)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
