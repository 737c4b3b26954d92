"""What a run is made of: trainings (their allowance and the planned task), their results,
and the committed rows; the words the run scheduler, the strategies and the early-stop rules share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from coopt.envs.base import Design
from coopt.workers.protocol import IndexStop

SEARCH, RETRAIN = "search", "retrain"


@dataclass(frozen=True)
class Allowance:
    """What one training gets: quantity, episode length, and its step upper bound."""

    quantity: int
    length: int
    steps: int


class Charged(Protocol):
    """What the scheduler needs of a result: its fitness and the steps it used (and,
    when present, ``resume``: the learner's state to continue from, ``curve``: its
    progress points as (steps, best fitness so far), and ``stopped_early``)."""

    fitness: float
    steps: int


@dataclass(frozen=True)
class PlannedTask:
    key: str
    phase: str
    design_id: int
    design: Design
    quantity: int
    length: int
    allowance: int
    seed: int
    rung: int = 0
    rung_budget: float = 1.0  # this training's fraction of the full budget per design
    resume: dict[str, Any] | None = None  # the learner state a promotion continues from
    send_resume: bool = False  # this training may be promoted and continued: its result carries its state
    stop_below: tuple[tuple[int, float], ...] | None = None  # early_stop: median's reference; None: off
    stop_final: tuple[int, float] | None = None  # early_stop: curve's (horizon, reference); None: off
    stop_index: IndexStop | None = None  # early_stop: gesp, ctalatii, ctalatii_gesp (the study's); None: off


@dataclass(frozen=True)
class Triggered:
    """A training a committed row triggers (phase retrain): a retrain at full budget (rung 0),
    or a promotion to ``rung`` that may continue from the learner state ``resume``."""

    design_id: int
    design: Design
    allowance: Allowance
    rung: int = 0
    resume: dict[str, Any] | None = None


@dataclass(frozen=True)
class Committed:
    """A result placed in canonical order, with the run's running totals."""

    task: PlannedTask
    result: Charged
    search_steps_total: int
    steps_total: int
    best_fitness: float  # best so far at this row's phase and rung
    is_new_best: bool
