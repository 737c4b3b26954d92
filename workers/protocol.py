"""The only messages between the coordinator and the workers.

A :class:`Task` is idempotent by ``task_id``: re-running it (after a worker or
coordinator died) with the same id and seed gives the same result, and the
coordinator counts it once.

Two optional parts make budgets follow the evidence:

- ``Task.resume`` / ``Result.resume``: a resumable learner's state. A
  successive-halving promotion carries its previous rung's ``Result.resume``
  and is charged only its new steps. The state is stored with the result, so
  a restarted coordinator replays the very same promotions.
- ``Task.stop_below`` (early stopping): pairs ``(steps, reference)``, sorted by
  steps; the worker stops the training at its first progress point whose best
  fitness so far is strictly below the reference of the last pair at or
  before its steps. ``None`` turns it off; ``[]`` records the training's
  progress points (``Result.curve``) without ever stopping it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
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
    resume: dict[str, Any] | None = None
    stop_below: list[tuple[int, float]] | None = None


def below_reference(stop_below: list[tuple[int, float]], steps: int, best_fitness: float) -> bool:
    """The median stopping rule at one progress point (see the module docstring)."""
    reference = None
    for at, value in stop_below:
        if at > steps:
            break
        reference = value
    return reference is not None and best_fitness < reference


@dataclass(frozen=True)
class Progress:
    """A running task's steps so far and its best fitness so far."""

    task_id: str
    steps: int
    physics_steps: int
    best_fitness: float


@dataclass(frozen=True)
class Result:
    """A finished task: what it cost, what it reached, and the controller to replay it.

    ``started_at`` / ``finished_at`` are epoch seconds on the worker's clock when
    the worker began and ended the task (problem and learner set-up included), so
    a worker's busy time and its idle gaps between tasks can be read from the
    log; results stored before they existed read as NaN.
    """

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
    stopped_early: bool = False
    resume: dict[str, Any] | None = None
    curve: list[tuple[int, float]] | None = None  # (steps, best fitness so far) at each progress point
    started_at: float = math.nan
    finished_at: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """The fields as a shallow dict: JSON-able as they are (``asdict``'s deep copy
        was a third of the coordinator's time per task)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Result":
        return cls(**data)
