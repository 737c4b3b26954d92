"""The only messages between the coordinator and the workers.

A :class:`Task` is idempotent by ``task_id``: re-running it (after a worker or
coordinator died) with the same id and seed gives the same result, and the
coordinator counts it once.

Two optional parts make budgets follow the evidence:

- ``Task.resume`` / ``Result.resume``: a resumable learner's state. A
  successive-halving promotion carries its previous rung's ``Result.resume``
  and is charged only its new steps. The state is stored with the result, so
  a restarted coordinator replays the very same promotions. Only a task with
  ``send_resume`` (one a promotion may continue) sends it back: a PPO state
  (weights, Adam's moments, the best controller) is a few hundred KB.
- ``Task.stop_below`` (``early_stop: median``): pairs ``(steps, reference)``,
  sorted by steps; the worker stops the training at its first progress point
  whose best fitness so far is strictly below the reference of the last pair
  at or before its steps. ``None`` turns it off; ``[]`` records the training's
  progress points (``Result.curve``) without ever stopping it.
- ``Task.stop_final`` (``early_stop: curve``): ``(horizon, reference)``; the
  worker stops the training at its first progress point where its best so far,
  extrapolated to ``horizon`` steps (:func:`extrapolated_final`), is strictly
  below the reference. ``None`` turns it off.
- ``Task.stop_index`` (``early_stop: gesp``, ``ctalatii``, ``ctalatii_gesp``, the study's
  own rules): an :class:`IndexStop`; the worker tests each progress point by its index
  in the training (:func:`index_predicate`). ``None`` turns it off.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

Phase = Literal["search", "retrain"]


@dataclass(frozen=True)
class IndexStop:
    """The study's early stopping of one training (``src/NestedOptimization.py`` ``next_inner``),
    tested at each progress point by its index ``i`` in the training (0, 1, ...) and the steps
    the training has used there.

    - A point with fewer than ``grace_steps`` steps is in the grace: nothing is tested, and
      ``g`` becomes its index (``g`` = -1 until then: a training with no point in the grace).
    - Otherwise a point at ``cap_steps`` steps or more stops the training.
    - Otherwise, with ``gesp`` (the reference's best so far at each index): stop if
      ``gesp[i - g] > obs[i]``; a missing or NaN reference value never stops.
    - And with ``ctalatii`` (the reference ratio r): ``p = int((i + 1) * r) - 1``, stop if
      ``p > 0`` and ``obs[i] == obs[p]`` (no improvement since index p).

    ``obs[i]`` is the training's best so far at index i, forced monotone as the study does
    (:func:`study_best`).
    """

    grace_steps: int
    cap_steps: int
    gesp: tuple[float, ...] | None = None
    ctalatii: float | None = None


def study_best(previous: float | None, value: float) -> float:
    """The study's best so far at a point: ``value`` at the first (``previous`` None), else
    ``max(value, previous)`` with Python's ``max``, so a NaN value makes a NaN best and the
    point after a NaN best starts again from its own value (as the study's running max)."""
    return value if previous is None else max(value, previous)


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
    send_resume: bool = False
    stop_below: list[tuple[int, float]] | None = None
    stop_final: tuple[int, float] | None = None
    stop_index: IndexStop | None = None

    @property
    def records_curve(self) -> bool:
        """Whether its result carries its curve: the rule's next references are made of curves."""
        return self.stop_below is not None or (self.stop_index is not None and self.stop_index.gesp is not None)


def index_predicate(rule: IndexStop) -> Callable[[int, float], bool]:
    """The study's rules over a training's progress points, fed in order (see :class:`IndexStop`)."""
    observed: list[float] = []
    last_grace = -1

    def stop(steps: int, best: float) -> bool:
        nonlocal last_grace
        i = len(observed)
        observed.append(study_best(observed[-1] if observed else None, best))
        if steps < rule.grace_steps:
            last_grace = i
            return False
        if steps >= rule.cap_steps:
            return True
        stopped = False
        if rule.gesp is not None:
            at = i - last_grace
            stopped = at < len(rule.gesp) and rule.gesp[at] > observed[i]
        if rule.ctalatii is not None:
            p = int((i + 1) * rule.ctalatii) - 1
            stopped = stopped or (p > 0 and observed[i] == observed[p])
        return stopped

    return stop


def below_reference(stop_below: list[tuple[int, float]], steps: int, best_fitness: float) -> bool:
    """The median stopping rule at one progress point (see the module docstring)."""
    reference = None
    for at, value in stop_below:
        if at > steps:
            break
        reference = value
    return reference is not None and best_fitness < reference


CURVE_MIN_POINTS = 3  # progress points before a curve is extrapolated
CURVE_MIN_FRACTION = 0.1  # of the horizon, seen before a curve is extrapolated


def extrapolated_final(points: Sequence[tuple[int, float]], horizon: int) -> float | None:
    """Where a best-so-far curve is heading at ``horizon`` steps (None: too early to say).

    The curve is taken as linear in log(steps) over its recent half (the points
    at or after half its current steps), a shape that keeps rising and so errs
    towards letting a training run: the prediction is the best so far plus
    that slope (never negative) times the log-steps still to go. Nothing is
    predicted before ``CURVE_MIN_POINTS`` points and ``CURVE_MIN_FRACTION`` of
    the horizon, nor from a curve with a non-finite value in its recent half.
    """
    if len(points) < CURVE_MIN_POINTS or points[-1][0] < CURVE_MIN_FRACTION * horizon or points[0][0] <= 0:
        return None
    steps = np.array([p[0] for p in points], dtype=float)
    best = np.array([p[1] for p in points], dtype=float)
    recent = steps >= steps[-1] / 2
    x, y = np.log(steps[recent]), best[recent]
    if not np.isfinite(y).all():
        return None
    slope = 0.0 if np.ptp(x) == 0 else max(0.0, float(np.polyfit(x, y, 1)[0]))
    return float(best[-1] + slope * (np.log(horizon) - x[-1]))


def stop_predicate(task: Task) -> Callable[[int, float], bool] | None:
    """The task's early-stopping rule over its progress points ``(steps, best so far)``, fed in
    order (None: the task is never stopped). The worker and the tests' fake workers share it."""
    if task.stop_below is not None:
        reference = task.stop_below
        return lambda steps, best: below_reference(reference, steps, best)
    if task.stop_final is not None:
        horizon, final_reference = task.stop_final
        points: list[tuple[int, float]] = []

        def below_final(steps: int, best: float) -> bool:
            points.append((steps, best))
            final = extrapolated_final(points, horizon)
            return final is not None and final < final_reference

        return below_final
    if task.stop_index is not None:
        return index_predicate(task.stop_index)
    return None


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
    def from_dict(cls, data: dict[str, Any]) -> Result:
        return cls(**data)
