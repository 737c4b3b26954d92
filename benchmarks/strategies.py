"""Beyond the study: do budgets that follow the evidence reach the study's best quality sooner?

Runs (or resumes) the specs under ``examples/beyond/`` and compares, per
problem, every configuration's final quality (mean over seeds with its
bootstrap band, as ``coopt report`` computes it) and the steps its mean
curve needs to reach the final mean of ``retrain_end @ 0.25`` (the study's
best configuration), with P(configuration > retrain_end @ 0.25) on final
values. The issue's target: that quality with at most half the steps on at
least two problems. Whatever it measures is printed, whichever way it falls.

A spec lists a strategy and budget once, so a variant with ``early_stop``
is its own experiment (``<problem>-median.yaml``); here its configurations
are labelled ``<strategy>+<early_stop> @ <budget>`` so the report's
statistics keep them apart.

    .venv/bin/python benchmarks/strategies.py [SPEC.yaml ...] [--out runs/beyond] [--workers N]
        [--seeds N] [--total-steps N] [--quantity Q] [--length L] [--population P] [--report-only]

Without specs: ``examples/beyond/rem2d.yaml`` and ``rem2d-median.yaml``. The
overrides scale a run down (a smoke test); the specs' own values are the
study's scale. A changed spec needs its own ``--out`` (a folder holds one).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopt.services.analysis import statistics  # noqa: E402
from coopt.services.experiment.runner import run_experiment  # noqa: E402
from coopt.services.experiment.spec import Experiment, parse_spec_text, validate  # noqa: E402
from coopt.services.storage.store import STORE_NAME, evaluations_table, open_read_only  # noqa: E402

REFERENCE = statistics.configuration_label(statistics.RETRAIN_END, 0.25)
DEFAULT_SPECS = [ROOT / "examples/beyond/rem2d.yaml", ROOT / "examples/beyond/rem2d-median.yaml"]


def load(path: Path, args: argparse.Namespace) -> Experiment:
    """A spec with the command line's scale overrides applied."""
    data = parse_spec_text(Path(path).read_text())
    if args.seeds is not None:
        data["seeds"] = args.seeds
    if args.total_steps is not None:
        data["total_steps"] = args.total_steps
    knobs = {k: v for k, v in (("quantity", args.quantity), ("length", args.length)) if v is not None}
    data["problem_params"] = {**data.get("problem_params", {}), **knobs}
    if args.population is not None:
        data["search_params"] = {**data.get("search_params", {}), "population": args.population}
    return validate(data)


def stored_log(folder: Path) -> pd.DataFrame:
    """An experiment's log: its Parquet export, or, while it still runs, its finished runs' rows
    read beside the writer from SQLite (a run still going would end early on every curve)."""
    if (folder / statistics.LOG_NAME).exists():
        return statistics.load(folder)
    conn = open_read_only(folder / STORE_NAME)
    try:
        frame = evaluations_table(conn).to_pandas()
        finished = {run_id for (run_id,) in conn.execute("SELECT run_id FROM runs WHERE status = 'finished'")}
    finally:
        conn.close()
    print(f"{folder.name}: still running; {len(finished)} finished runs", file=sys.stderr)
    return frame[frame["run_id"].isin(finished)]


def frame_of(experiment: Experiment, folder: Path) -> pd.DataFrame:
    """The experiment's log, with early-stopping variants labelled apart and run ids made unique."""
    frame = stored_log(folder)
    variant = {
        run.run_id: f"{run.strategy.name}+{run.strategy.early_stop}" if run.strategy.early_stop else run.strategy.name
        for run in experiment.runs
    }
    frame["strategy"] = frame["run_id"].map(variant)
    frame["run_id"] = experiment.name + "/" + frame["run_id"]
    return frame


def steps_to_reach(band: statistics.Band, target: float) -> float:
    """The first step count at which a configuration's mean curve reaches ``target`` (NaN: never)."""
    reached = np.flatnonzero(band.mean >= target)
    return float(band.x[reached[0]]) if len(reached) else float("nan")


def table(frame: pd.DataFrame, *, points: int, resamples: int) -> pd.DataFrame:
    quality = statistics.curves(frame, points=points)
    summary = statistics.summary(frame, quality, resamples=resamples)
    target = summary.loc[REFERENCE, "final_mean"] if REFERENCE in summary.index else float("nan")
    total = float(frame["total_steps"].max())
    labels = pd.Series(
        [statistics.configuration_label(s, b) for s, b in zip(frame["strategy"], frame["budget_per_design"])],
        index=frame.index,
    )
    stopped = frame["stopped_early"].astype(float).groupby([labels, frame["run_id"]]).sum().groupby(level=0).mean()
    rows = []
    for curve in quality:
        row = summary.loc[curve.label]
        reach = steps_to_reach(statistics.band(curve, resamples=resamples), target)
        name = statistics.improvement_column(REFERENCE)
        rows.append(
            {
                "configuration": curve.label,
                "runs": int(row["runs"]),
                "final mean [band]": f"{row['final_mean']:.4g} [{row['final_low']:.4g}, {row['final_high']:.4g}]",
                f"steps to {REFERENCE}'s final mean": reach,
                "share of total": reach / total,
                f"P(> {REFERENCE}) [band]": "-"
                if curve.label == REFERENCE or name not in row
                else f"{row[name]:.2f} [{row[f'{name} low']:.2f}, {row[f'{name} high']:.2f}]",
                "designs per run": row["designs_per_run"],
                "stopped early per run": stopped.get(curve.label, 0.0),
                "unused steps": total - row["search_steps_per_run"] - row["retrain_steps_per_run"],
            }
        )
    return pd.DataFrame(rows).set_index("configuration")


def markdown(frame: pd.DataFrame) -> str:
    """A Markdown table (numbers to 4 significant digits), without pandas' optional tabulate."""

    def cell(value) -> str:
        return f"{value:.4g}" if isinstance(value, float) else str(value)

    header = [frame.index.name, *frame.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += [
        "| " + " | ".join(cell(v) for v in (label, *row)) + " |"
        for label, row in zip(frame.index, frame.itertuples(index=False))
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("specs", nargs="*", type=Path, default=DEFAULT_SPECS)
    parser.add_argument("--out", type=Path, default=ROOT / "runs/beyond")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--total-steps", type=int, default=None)
    parser.add_argument("--quantity", type=int, default=None)
    parser.add_argument("--length", type=int, default=None)
    parser.add_argument("--population", type=int, default=None)
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--resamples", type=int, default=2000)
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="tables of what is stored under --out (finished runs of experiments still going), running nothing",
    )
    args = parser.parse_args()

    frames: dict[str, list[pd.DataFrame]] = {}
    for path in args.specs:
        experiment = load(path, args)
        if args.report_only:
            folder = args.out / experiment.name
            if not (folder / STORE_NAME).exists():
                print(f"{experiment.name}: nothing stored under {args.out}", file=sys.stderr)
                continue
        else:
            folder = run_experiment(experiment, args.out, workers=args.workers, progress=False)
        frames.setdefault(experiment.spec.problem, []).append(frame_of(experiment, folder))
    for problem, parts in frames.items():
        print(f"\n## {problem}\n")
        print(markdown(table(pd.concat(parts, ignore_index=True), points=args.points, resamples=args.resamples)))


if __name__ == "__main__":
    main()
