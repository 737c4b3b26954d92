"""The evaluation log: one row per trained design and per retraining.

Rows live in the run's SQLite file while the experiment runs (so a crash loses
nothing) and are exported to ``evaluations.parquet`` sorted in canonical order
(run, then design order, search before retrain), so the file is the same
whatever the number of workers or the order in which tasks finished.

Column meanings:
- ``phase``: ``search`` (reduced budget per design) or ``retrain`` (more budget
  for a design the search chose: full budget, or a successive-halving rung).
- ``rung``: successive_halving's rung (0 = the search's budget, phase search;
  1, 2, ... phase retrain); 0 for every other strategy.
- ``rung_budget``: the row's training as a fraction of the full budget per
  design: ``budget_per_design`` for search rows, 1.0 for retrains,
  ``min(budget_per_design x eta^rung, 1)`` for successive_halving. The
  two-phase strategies' quality rows are the retrain rows at 1.0.
- ``design_id``: index of the design in its run's search order; a retrain row
  carries the id of the design it retrained.
- ``steps``: steps charged for this row in the problem's step unit;
  ``physics_steps`` the raw solver steps behind them. A successive-halving
  promotion that resumed its previous rung's training is charged only its
  new steps (``quantity`` is still the rung's total).
- ``search_steps_total`` / ``steps_total``: cumulative per run in canonical
  order, search only / everything including retraining. The last
  ``steps_total`` of a run equals its ledger.
- ``best_fitness`` / ``is_new_best``: best so far *within the row's phase and
  rung*: best reduced-budget fitness for search rows, best retrained fitness
  for retrain rows (for successive_halving, best at that rung).
- ``stopped_early``: the training was stopped by ``early_stop`` before it
  used its allowance; its fitness and steps are what it reached and used.
- ``retrain_seed``: ``search`` (a retrain reuses its design's search-training
  seed, the study's) or ``fresh`` (an independent seed); see ``strategies/run.py``.
- ``node_id`` / ``worker``: the Ray node and the trainer actor that ran the task.
- ``wall_s`` / ``cpu_s``: the training's own wall and CPU seconds on the worker.
- ``started_at`` / ``finished_at``: epoch seconds on the worker's clock when the
  worker began the task (problem and learner set-up included) and handed its
  result back; a worker's gaps between them are the time it waited for work.
  Null (NaN in pandas) in rows whose result was stored before they existed.
- ``design``, ``complexity_detail``, ``controller``: JSON strings.
"""

from __future__ import annotations

import pyarrow as pa

SCHEMA = pa.schema(
    [
        ("experiment", pa.string()),
        ("run_id", pa.string()),
        ("problem", pa.string()),
        ("learner", pa.string()),
        ("strategy", pa.string()),
        ("budget_per_design", pa.float64()),
        ("knob", pa.string()),
        ("seed", pa.int64()),
        ("retrain_seed", pa.string()),
        ("total_steps", pa.int64()),
        ("task_id", pa.string()),
        ("phase", pa.string()),
        ("rung", pa.int64()),
        ("rung_budget", pa.float64()),
        ("design_id", pa.int64()),
        ("design", pa.string()),
        ("complexity", pa.int64()),
        ("complexity_detail", pa.string()),
        ("quantity", pa.int64()),
        ("length", pa.int64()),
        ("steps", pa.int64()),
        ("physics_steps", pa.int64()),
        ("search_steps_total", pa.int64()),
        ("steps_total", pa.int64()),
        ("fitness", pa.float64()),
        ("best_fitness", pa.float64()),
        ("is_new_best", pa.bool_()),
        ("controller", pa.string()),
        ("node_id", pa.string()),
        ("worker", pa.string()),
        ("wall_s", pa.float64()),
        ("cpu_s", pa.float64()),
        ("started_at", pa.float64()),
        ("finished_at", pa.float64()),
        ("failed", pa.bool_()),
        ("stopped_early", pa.bool_()),
    ]
)

COLUMNS = SCHEMA.names
# Columns that depend on where and how fast a task ran, not on what it computed.
TIMING_COLUMNS = ("node_id", "worker", "wall_s", "cpu_s", "started_at", "finished_at")
