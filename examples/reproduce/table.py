"""The README's reproduction table for one problem, from two finished experiments.

    python examples/reproduce/table.py runs/reproduce-rem2d runs/reproduce-rem2d-fresh

The first folder holds the study's Experiment 1 with ``retrain_seed: search``
(single_phase @ 1 and @ 0.25, retrain_end and retrain_every_new_best @ 0.25),
the second the two-phase strategies again with ``retrain_seed: fresh`` (their
search rows are the same designs, only the retrains differ; single_phase
runs never retrain, so the fresh side borrows them from the first folder).
Prints, in Markdown, the final quality of every configuration as coopt's
report computes it and as the study's code did (``--as-study``), for both
retrain seeds, and P(retrain_end > single_phase) on final values.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from coopt.services.analysis import as_study, statistics
from coopt.services.analysis.report import format_interval

SINGLE = statistics.SINGLE_PHASE


def coopt_table(frame: pd.DataFrame) -> pd.DataFrame:
    return statistics.summary(frame, statistics.curves(frame, reconstruct_retrain_end=True))


def study_table(frame: pd.DataFrame) -> pd.DataFrame:
    kept = as_study.prepare(frame)
    return statistics.summary(kept, as_study.quality_curves(kept), confidence=as_study.CONFIDENCE)


def cell(table: pd.DataFrame, label: str, column: str = "final") -> str:
    if label not in table.index:
        return "-"
    row = table.loc[label]
    if column == "final":
        return format_interval(row["final_mean"], row["final_low"], row["final_high"])
    name = statistics.improvement_column(column)
    return format_interval(row[name], row[f"{name} low"], row[f"{name} high"]) if name in row else "-"


def main(search_dir: str, fresh_dir: str) -> None:
    search = statistics.load(search_dir)
    fresh = pd.concat([search[search["strategy"] == SINGLE], statistics.load(fresh_dir)], ignore_index=True)
    tables = {
        "coopt, search seed": coopt_table(search),
        "coopt, fresh seed": coopt_table(fresh),
        "as study, search seed": study_table(search),
        "as study, fresh seed": study_table(fresh),
    }
    budget = float(search.loc[search["strategy"] != SINGLE, "budget_per_design"].min())
    end = statistics.configuration_label(statistics.RETRAIN_END, budget)
    rebuilt = statistics.reconstructed_label(budget)
    labels = [
        statistics.configuration_label(SINGLE, 1.0),
        statistics.configuration_label(SINGLE, budget),
        end,
        statistics.configuration_label(statistics.EVERY_NEW_BEST, budget),
        rebuilt,
    ]
    header = ["final quality [band]", *tables]
    print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for label in labels:
        print(f"| {label} | " + " | ".join(cell(t, label) for t in tables.values()) + " |")
    for against in labels[:2]:
        # coopt's own: the executed retrain_end runs where there are some, else the reconstruction
        print(
            f"| P(retrain end > {against}) | "
            + " | ".join(
                cell(t, end if name.startswith("coopt") and end in t.index else rebuilt, against)
                for name, t in tables.items()
            )
            + " |"
        )
    runs = search.groupby("strategy")["run_id"].nunique().to_dict()
    print(f"\nruns per configuration: {runs}; total steps per run: {int(search['total_steps'].max()):,}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(*(str(Path(a)) for a in sys.argv[1:]))
