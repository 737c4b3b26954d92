"""Time ``write_report`` on a synthetic log at the study's scale.

60 seeds x 9 configurations (single_phase @ 1/0.5/0.25, retrain_end and
retrain_every_new_best @ 0.5/0.25/0.1), ~300 designs per run, written with
the real schema. The report must stay vectorised: target < 60 s on one core.

    .venv/bin/python benchmarks/report.py [--seeds 60] [--designs 300] [--keep DIR]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core, before numpy
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopt.services.analysis.report import write_report  # noqa: E402
from coopt.services.analysis.statistics import LOG_NAME  # noqa: E402
from coopt.services.storage.evaluation_log import COLUMNS, SCHEMA  # noqa: E402

STUDY_CONFIGURATIONS = (
    ("single_phase", 1.0),
    ("single_phase", 0.5),
    ("single_phase", 0.25),
    ("retrain_end", 0.5),
    ("retrain_end", 0.25),
    ("retrain_end", 0.1),
    ("retrain_every_new_best", 0.5),
    ("retrain_every_new_best", 0.25),
    ("retrain_every_new_best", 0.1),
)


def _configuration(
    strategy: str, budget: float, seeds: int, designs: int, total: int, rng: np.random.Generator
) -> pd.DataFrame:
    """All runs of one configuration, vectorised over seeds x design slots.

    Slot 2i is design i's search row, slot 2i+1 its retrain row; slots that
    the strategy would not run (or that exceed the budget) are masked out.
    retrain_end holds one full retrain back and appends it after its search.
    """
    held_back = 1.0 / budget if strategy == "retrain_end" else 0.0
    mean_cost = total / (designs + held_back)
    search_cost = rng.integers(int(0.9 * mean_cost), int(1.1 * mean_cost) + 1, (seeds, designs))
    retrain_cost = (search_cost / budget).astype(np.int64)
    quality = rng.normal(size=(seeds, designs)) + 0.3 * np.log1p(np.arange(designs))
    search_fit = quality + rng.normal(scale=1.0 - budget + 0.05, size=(seeds, designs))
    retrain_fit = quality + rng.normal(scale=0.05, size=(seeds, designs))
    new_best = search_fit >= np.maximum.accumulate(search_fit, axis=1)
    retrain = new_best if strategy == "retrain_every_new_best" else np.zeros_like(new_best)
    steps = np.stack([search_cost, np.where(retrain, retrain_cost, 0)], axis=2).reshape(seeds, -1)
    present = np.stack([np.ones_like(retrain), retrain], axis=2).reshape(seeds, -1)
    present &= np.cumsum(steps, axis=1) <= total - int(held_back * 1.1 * mean_cost)
    run, slot = np.nonzero(present)
    design = slot // 2
    phase = np.where(slot % 2 == 0, "search", "retrain")
    rows = pd.DataFrame(
        {
            "run": run,
            "slot": slot,
            "phase": phase,
            "design_id": design,
            "steps": steps[run, slot],
            "fitness": np.where(phase == "search", search_fit[run, design], retrain_fit[run, design]),
            "quality": quality[run, design],
        }
    )
    if strategy == "retrain_end":
        rows = pd.concat([rows, _final_retrain(rows, retrain_cost, retrain_fit, quality)], ignore_index=True)
    rows = rows.sort_values(["run", "slot"], kind="stable", ignore_index=True)
    rows["complexity"] = (4 + 2 * rows["quality"] + 3 * budget).clip(lower=1).astype(np.int64)
    return _derive(rows.drop(columns=["slot", "quality"]), strategy, budget, total)


def _final_retrain(
    rows: pd.DataFrame, retrain_cost: np.ndarray, retrain_fit: np.ndarray, quality: np.ndarray
) -> pd.DataFrame:
    """retrain_end's one retrain row per run: the best-by-search design, last."""
    best = rows.loc[rows.groupby("run")["fitness"].idxmax(), ["run", "design_id"]]
    run, design = best["run"].to_numpy(), best["design_id"].to_numpy()
    return pd.DataFrame(
        {
            "run": run,
            "slot": np.iinfo(np.int64).max,
            "phase": "retrain",
            "design_id": design,
            "steps": retrain_cost[run, design],
            "fitness": retrain_fit[run, design],
            "quality": quality[run, design],
        }
    )


def _derive(frame: pd.DataFrame, strategy: str, budget: float, total: int) -> pd.DataFrame:
    """Fill cumulative, best-so-far and bookkeeping columns as the log defines them."""
    by_run = frame.groupby("run")
    search = frame["phase"] == "search"
    frame["steps_total"] = by_run["steps"].cumsum()
    frame["search_steps_total"] = frame["steps"].where(search, 0).groupby(frame["run"]).cumsum()
    by_phase = frame.groupby(["run", "phase"])
    frame["best_fitness"] = by_phase["fitness"].cummax()
    previous = frame.groupby(["run", "phase"])["best_fitness"].shift()
    frame["is_new_best"] = previous.isna() | (frame["fitness"] > previous)
    seed = frame["run"].to_numpy()
    # each run on a worker of its own, one task after the other at 10k steps per second
    started_at = 1.8e9 + (frame["steps_total"] - frame["steps"]) / 1e4
    run_id = pd.Series([f"{strategy}-{budget:g}-{s}" for s in range(seed.max() + 1)])[seed].to_numpy()
    return frame.assign(
        experiment="benchmark",
        run_id=run_id,
        problem="synthetic",
        learner="cmaes",
        strategy=strategy,
        budget_per_design=budget,
        knob="quantity",
        seed=seed,
        retrain_seed="search",
        total_steps=total,
        rung=0,
        rung_budget=np.where(search, budget, 1.0),
        stopped_early=False,
        task_id=run_id,
        design='{"modules": [1, 2, 3]}',
        complexity_detail='{"joints": 0}',
        quantity=64,
        length=424,
        physics_steps=frame["steps"] * 4,
        controller='{"params": [0.1, 0.2, 0.3]}',
        node_id=[f"node-{s % 2}" for s in seed],
        worker=[f"{strategy}-{budget:g}-w{s}" for s in seed],
        wall_s=frame["steps"] / 1e4,
        cpu_s=frame["steps"] / 1e4,
        started_at=started_at,
        finished_at=started_at + frame["steps"] / 1e4,
        failed=False,
    )[COLUMNS]


def synthetic_log(
    *, seeds: int = 60, designs: int = 300, total_steps: int = 8_000_000, rng_seed: int = 0
) -> pd.DataFrame:
    """A log with the study's configurations, plausible numbers and the real schema."""
    rng = np.random.default_rng(rng_seed)
    parts = [_configuration(s, b, seeds, designs, total_steps, rng) for s, b in STUDY_CONFIGURATIONS]
    return pd.concat(parts, ignore_index=True)


def write_log(frame: pd.DataFrame, experiment_dir: Path) -> Path:
    """Write ``frame`` as the experiment's evaluations.parquet with the real schema."""
    experiment_dir.mkdir(parents=True, exist_ok=True)
    path = experiment_dir / LOG_NAME
    pq.write_table(pa.Table.from_pandas(frame, schema=SCHEMA, preserve_index=False), path)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=60)
    parser.add_argument("--designs", type=int, default=300)
    parser.add_argument("--keep", type=Path, help="write the log and report here instead of a temp dir")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        directory = args.keep or Path(scratch)
        frame = synthetic_log(seeds=args.seeds, designs=args.designs)
        write_log(frame, directory)
        runs = frame["run_id"].nunique()
        print(f"log: {len(frame):,} rows, {runs} runs, {frame.groupby('run_id').size().mean():.0f} rows per run")
        start, cpu = time.perf_counter(), time.process_time()
        written = write_report(directory, reconstruct_retrain_end=True)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        print(f"write_report: {wall:.1f} s wall, {cpu:.1f} s CPU, {len(written)} files -> {directory}")


if __name__ == "__main__":
    main()
