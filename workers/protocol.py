"""The only messages between the coordinator and the workers.

A :class:`Task` is idempotent by ``task_id``: re-running it (after a worker or
coordinator died) with the same id and seed gives the same result, and the
coordinator counts it once.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

Phase = Literal["search", "retrain"]


@dataclass(frozen=True)
class Task:
    """Train a controller for ``design`` from scratch within ``allowance`` steps."""

    task_id: str
    run_id: str
    problem: str
    problem_params: dict[str, Any]
    learner: str
    learner_params: dict[str, Any]
    phase: Phase
    design_id: int
    design: dict[str, Any]
    quantity: int
    length: int
    allowance: int
    seed: int


@dataclass(frozen=True)
class Progress:
    """A running task's steps so far and its best fitness so far."""

    task_id: str
    steps: int
    physics_steps: int
    best_fitness: float


@dataclass(frozen=True)
class Result:
    """A finished task: what it cost, what it reached, and the controller to replay it."""

    task_id: str
    fitness: float
    steps: int
    physics_steps: int
    wall_s: float
    cpu_s: float
    controller: dict[str, Any]
    failed: bool
    failure_reason: str | None = None
    node_id: str = ""
    worker: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Result":
        return cls(**data)
