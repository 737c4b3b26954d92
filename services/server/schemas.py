"""The service's typed messages: what the REST API returns and streams.

They live apart from the routes (``services/server/app.py``) because the coordinator
builds them too: it renders each experiment's status once per change, and the
API hands out those bytes as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, Field

ExperimentState = Literal["running", "finished", "cancelled", "failed", "incomplete"]
RunState = ExperimentState
TERMINAL_STATES = ("finished", "cancelled", "failed")  # an experiment or run in one of them never runs again
PoolState = Literal["idle", "starting", "ready", "failed"]
EventKind = Literal["task_started", "progress", "result", "evaluation", "new_best", "run_finished", "status"]


@dataclass(frozen=True)
class Limits:
    """What the server accepts; each violation is a 4xx whose detail names the field."""

    max_body_bytes: int = 1 << 20
    max_seeds: int = 100
    max_total_steps: int = 10**10
    max_experiments: int = 4  # running at once


class PhaseSteps(BaseModel):
    search: int
    retrain: int


class LedgerStatus(BaseModel):
    """A run's step ledger: settled (used) and in-flight (reserved) steps, by phase."""

    total: int
    used: int
    reserved: int
    remaining: int
    used_by_phase: PhaseSteps
    reserved_by_phase: PhaseSteps


class RunStatus(BaseModel):
    run_id: str
    configuration: str = Field(description="strategy @ budget_per_design")
    seed: int
    status: RunState
    ledger: LedgerStatus
    evaluations: int = Field(description="committed rows, search and retrain")
    designs: int = Field(description="designs evaluated by the search")
    best_search_fitness: float | None
    best_retrain_fitness: float | None


class Links(BaseModel):
    status: str
    events: str
    cancel: str
    evaluations: str
    summary: str
    figures: dict[str, str]


class ExperimentStatus(BaseModel):
    id: str
    status: ExperimentState
    error: str | None = None
    problem: str
    submitted_at: float | None = Field(None, description="Unix time")
    finished_at: float | None = Field(None, description="Unix time")
    steps_total: int = Field(description="sum of the runs' budgets")
    steps_used: int
    steps_reserved: int
    designs: int
    evaluations: int
    best: dict[str, float | None] = Field(description="best quality so far per configuration")
    runs: list[RunStatus]
    links: Links


class Submitted(BaseModel):
    id: str
    status: ExperimentState
    links: Links


class WorkerStatus(BaseModel):
    worker: str
    node_id: str
    pid: int
    task_id: str | None
    experiment: str | None
    busy_fraction: float = Field(ge=0.0, le=1.0)


class Health(BaseModel):
    status: Literal["ok"]
    pool: PoolState
    pool_error: str | None
    workers: int
    experiments_running: int


class Summary(BaseModel):
    id: str
    status: ExperimentState
    markdown: str = Field(description="summary.md of the report")
    table: list[dict[str, Any]] = Field(description="summary.csv of the report, one object per configuration")


class Event(BaseModel):
    """One Server-Sent Event's payload; ``kind`` is also the SSE event name."""

    kind: EventKind
    experiment: str
    data: dict[str, Any]


class Problem(BaseModel):
    """Every 4xx body: the message names the offending field first."""

    detail: str
