"""The evaluation log: one row per trained design and per retraining.

Rows live in the run's SQLite file while the experiment runs (so a crash loses
nothing) and are exported to ``evaluations.parquet`` sorted in canonical order
(run, then design order, search before retrain), so the file is the same
whatever the number of workers or the order in which tasks finished.

Column meanings:
- ``phase``: ``search`` (reduced budget per design) or ``retrain`` (full budget).
- ``design_id``: index of the design in its run's search order; a retrain row
  carries the id of the design it retrained.
- ``steps``: steps charged for this row in the problem's step unit;
  ``physics_steps`` the raw solver steps behind them.
- ``search_steps_total`` / ``steps_total``: cumulative per run in canonical
  order, search only / everything including retraining. The last
  ``steps_total`` of a run equals its ledger.
- ``best_fitness`` / ``is_new_best``: best so far *within the row's phase*:
  best reduced-budget fitness for search rows, best retrained fitness for
  retrain rows.
- ``retrain_seed``: ``search`` (a retrain reuses its design's search-training
  seed, the study's) or ``fresh`` (an independent seed); see ``strategies/run.py``.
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
        ("wall_s", pa.float64()),
        ("cpu_s", pa.float64()),
        ("failed", pa.bool_()),
    ]
)

COLUMNS = SCHEMA.names
# Columns that depend on where and how fast a task ran, not on what it computed.
TIMING_COLUMNS = ("node_id", "wall_s", "cpu_s")
