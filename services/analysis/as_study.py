"""The study's figures computed as its code computed them, from coopt's log.

``coopt report DIR --as-study`` redraws the four figures the way
``src/plot_src.py`` of EtorArza/co-optimization-two-phase computed them, so a
reader can put coopt's numbers next to the paper's. coopt's own curves
(``services/analysis/statistics.py``) stay the default: they charge retraining against
the budget and plot what a user of each strategy would really get.

The study's columns, in coopt's log:

- level 2 / level 3 rows: ``phase`` search / retrain; ``f`` = ``fitness``;
  ``f_best`` = ``best_fitness`` (best within the level: for level 3, the best
  over *all* retrains so far);
- ``step`` (search steps; the study's runs stopped on it) = ``search_steps_total``;
- ``step_including_reeval`` = ``steps_total``;
- ``step_reeval_end`` = ``step`` + the steps of the run's first retrain
  (``read_comparison_parameter_csvs``: the difference of the first two rows).

The study's rules, applied here exactly:

- x: ``np.linspace(0, total_steps, 100)``; a seed's value at x comes from its
  last row *strictly before* x (Experiment 1 and complexity first truncate x
  to an integer), the first such row when several share that x (pandas
  ``idxmax``);
- bands: 2000 bootstrap resamples of the mean over the seeds that have a
  value, 5% and 95% quantiles (a 90% band; the paper's text says 95%);
- Experiment 1 and complexity keep a point where at least 0.75 x the seeds
  have a value;
- Experiment 2 and P(best identified) leave out budgets 0.75 and 1.0, loop
  over seeds ``first + 1 .. first + n`` (the study's seeds were 1..60 and its
  loop ran over 2..61: the first seed is left out and a seed that does not
  exist counts as 0 everywhere), and count a seed without a value at x as 0
  (``np.nan_to_num``);
- runs whose final steps fall below 0.95 x the mean are dropped first (the
  study's guard against crashed runs). The study compared its search-step
  counter across all runs, which all searched to the same 8e6; coopt's runs
  pay for retraining from the same total and a complete run stops when its
  next design no longer fits, so their final ``steps_total`` differs by
  strategy (a retrain_every_new_best run can leave a whole retrain unused):
  here each run is compared with the mean of its own configuration.

Where the study drew a configuration from its runs, the corresponding coopt
runs are used: "single phase" curves from ``single_phase`` runs (the study
used the search rows of its retrain-every-new-best runs; with equal seeds
coopt's single_phase runs search the same designs row for row and go on to
the full budget), "two phase, retrain end" reconstructed from
``retrain_every_new_best`` runs. coopt's every-new-best runs paid for their
retrains, so they searched less than the study's did, and their
reconstruction holds its last value to the end of the axis as the study's
code would.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from coopt.services.analysis import statistics
from coopt.services.analysis.statistics import EVERY_NEW_BEST, RETRAIN_END, SINGLE_PHASE, Band, Curve

POINTS = 100
CONFIDENCE = 0.90
COVERAGE = 0.75
SHORT_RUN_FRACTION = 0.95
EXPERIMENT_2_LEFT_OUT = (0.75, 1.0)


class AsStudyError(ValueError):
    """The log lacks the rows the study's figures are drawn from."""


# ------------------------------------------------------------------ values


def _per_seed(
    runs: pd.DataFrame,
    rows: pd.DataFrame,
    x: np.ndarray,
    value: np.ndarray,
    grid: np.ndarray,
    *,
    first_of_equal_x: bool,
) -> np.ndarray:
    """``out[i, j]``: value of run ``runs.index[i]``'s last row with x < grid[j]."""
    events = pd.DataFrame({"run_id": rows["run_id"].to_numpy(), "x": x, "value": value})
    if first_of_equal_x:
        events = events.drop_duplicates(["run_id", "x"], keep="first")
    codes = runs.index.get_indexer(events["run_id"])
    ours = codes >= 0
    return statistics.step_matrix(
        codes[ours], events["x"].to_numpy()[ours], events["value"].to_numpy()[ours], len(runs), grid, strict=True
    )


def _runs_of(frame: pd.DataFrame, strategy: str) -> pd.DataFrame:
    """One row per run of ``strategy`` (index run_id) with its budget and seed, seeds ascending."""
    rows = frame[frame["strategy"] == strategy]
    runs = rows.groupby("run_id", sort=False)[["budget_per_design", "seed"]].first()
    return runs.sort_values(["budget_per_design", "seed"], ascending=[False, True])


def _curve(
    label: str,
    strategy: str,
    budget: float,
    reconstructed: bool,
    runs: pd.DataFrame,
    values: np.ndarray,
    grid: np.ndarray,
) -> Curve:
    present = (~np.isnan(values)).sum(axis=0)
    return Curve(
        label=label,
        strategy=strategy,
        budget_per_design=budget,
        reconstructed=reconstructed,
        seeds=runs["seed"].to_numpy(),
        x=grid,
        values=values,
        kept=(present > 0) & (present >= COVERAGE * len(runs)),
    )


def _retrain_end_steps(frame: pd.DataFrame) -> pd.Series:
    """``step_reeval_end`` of every retrain row: search steps + the run's first retrain's steps."""
    retrains = frame[frame["phase"] == "retrain"]
    return retrains["search_steps_total"] + retrains.groupby("run_id", sort=False)["steps"].transform("first")


# -------------------------------------------------------------- the figures


def quality_curves(frame: pd.DataFrame, *, points: int = POINTS) -> list[Curve]:
    """Experiment 1 (``_plot_exp1_two_phase_vs_one_phase``): f_best against step.

    Single phase: best search fitness of single_phase runs at search steps.
    Two phase, retrain end: for each retrain_every_new_best budget, the best
    retrained fitness so far (f_best, not the latest retrain's f) at
    step_reeval_end.
    """
    grid = np.floor(_grid(frame, points))
    curves = []
    single = _runs_of(frame, SINGLE_PHASE)
    search = frame[(frame["strategy"] == SINGLE_PHASE) & (frame["phase"] == "search")]
    for budget, runs in single.groupby("budget_per_design", sort=False):
        values = _per_seed(
            runs,
            search,
            search["search_steps_total"].to_numpy(),
            search["best_fitness"].to_numpy(),
            grid,
            first_of_equal_x=True,
        )
        curves.append(
            _curve(
                statistics.configuration_label(SINGLE_PHASE, budget), SINGLE_PHASE, budget, False, runs, values, grid
            )
        )
    every = frame[frame["strategy"] == EVERY_NEW_BEST]
    retrains = every[every["phase"] == "retrain"]
    x = _retrain_end_steps(every).to_numpy()
    for budget, runs in _runs_of(frame, EVERY_NEW_BEST).groupby("budget_per_design", sort=False):
        values = _per_seed(runs, retrains, x, retrains["best_fitness"].to_numpy(), grid, first_of_equal_x=True)
        curves.append(_curve(statistics.reconstructed_label(budget), RETRAIN_END, budget, True, runs, values, grid))
    return curves


def _study_seed_loop(runs: pd.DataFrame, values: np.ndarray) -> np.ndarray:
    """Rows for the study's seeds ``first + 1 .. first + n``, NaN counted as 0."""
    by_seed = dict(zip(runs["seed"], values))
    first, n = int(runs["seed"].min()), len(runs)
    looped = [by_seed.get(seed, np.zeros(values.shape[1])) for seed in range(first + 1, first + 1 + n)]
    return np.nan_to_num(np.array(looped), nan=0.0)


def _experiment_2_budgets(frame: pd.DataFrame) -> Iterable[tuple[float, pd.DataFrame, pd.DataFrame]]:
    """(budget, runs, retrain rows) of the retrain_every_new_best budgets Experiment 2 shows."""
    every = frame[frame["strategy"] == EVERY_NEW_BEST]
    for budget, runs in _runs_of(frame, EVERY_NEW_BEST).groupby("budget_per_design", sort=False):
        if budget not in EXPERIMENT_2_LEFT_OUT:
            rows = every[(every["budget_per_design"] == budget) & (every["phase"] == "retrain")]
            yield budget, runs, rows


def every_new_best_minus_end(frame: pd.DataFrame, *, resamples: int, seed: int, points: int = POINTS) -> list[Band]:
    """``_plot_performance_reeval_every_best_vs_end``: per seed and x, f_best of the latest
    retrain by step_including_reeval minus f of the latest retrain by step_reeval_end."""
    grid = _grid(frame, points)
    total = frame["total_steps"].max()
    bands = []
    for budget, runs, rows in _experiment_2_budgets(frame):
        end_rows = rows[rows["search_steps_total"] < total]
        end = _per_seed(
            runs,
            end_rows,
            _retrain_end_steps(end_rows).to_numpy(),
            end_rows["fitness"].to_numpy(),
            grid,
            first_of_equal_x=True,
        )
        every_rows = rows[rows["steps_total"] < total]
        every = _per_seed(
            runs,
            every_rows,
            every_rows["steps_total"].to_numpy(),
            every_rows["best_fitness"].to_numpy(),
            grid,
            first_of_equal_x=True,
        )
        values = _study_seed_loop(runs, every - end)
        bands.append(_band(f"@ {budget:g}", grid, values, resamples=resamples, seed=seed))
    return bands


def p_best_identified(frame: pd.DataFrame, *, resamples: int, seed: int, points: int = POINTS) -> list[Band]:
    """``_plot_probability_of_choosing_best_morphology``: per seed and x, whether the latest
    retrain by search steps has f == f_best."""
    grid = _grid(frame, points)
    total = frame["total_steps"].max()
    bands = []
    for budget, runs, rows in _experiment_2_budgets(frame):
        rows = rows[rows["search_steps_total"] < total]
        identified = (rows["fitness"] == rows["best_fitness"]).astype(float).to_numpy()
        values = _per_seed(runs, rows, rows["search_steps_total"].to_numpy(), identified, grid, first_of_equal_x=True)
        bands.append(_band(f"@ {budget:g}", grid, _study_seed_loop(runs, values), resamples=resamples, seed=seed))
    return bands


def complexity_curves(frame: pd.DataFrame, *, points: int = POINTS) -> list[Curve]:
    """``_plot_exp4_size`` (the study's "single phase" curves): complexity of the search row
    with the highest f before x (the first to reach it), per single_phase budget, against
    search steps."""
    grid = np.floor(_grid(frame, points))
    curves = []
    search = frame[(frame["strategy"] == SINGLE_PHASE) & (frame["phase"] == "search")]
    best = search[search["is_new_best"].astype(bool)]
    for budget, runs in _runs_of(frame, SINGLE_PHASE).groupby("budget_per_design", sort=False):
        values = _per_seed(
            runs,
            best,
            best["search_steps_total"].to_numpy(),
            best["complexity"].astype(float).to_numpy(),
            grid,
            first_of_equal_x=False,
        )
        curves.append(
            _curve(
                statistics.configuration_label(SINGLE_PHASE, budget), SINGLE_PHASE, budget, False, runs, values, grid
            )
        )
    return curves


# -------------------------------------------------------------- statistics


def _grid(frame: pd.DataFrame, points: int) -> np.ndarray:
    """``np.linspace(0, total_steps, points)``, the study's x (100 points)."""
    return np.linspace(0.0, float(frame["total_steps"].max()), points)


def _band(label: str, x: np.ndarray, values: np.ndarray, *, resamples: int, seed: int) -> Band:
    """``bootstrap_mean_and_confiance_interval`` at every point: resample the seeds that have a
    value there, 5% and 95% quantiles of the resampled means (seeded here; the study's was not)."""
    rng = np.random.default_rng(seed)
    mean, low, high = (np.full(values.shape[1], np.nan) for _ in range(3))
    for j in range(values.shape[1]):
        data = values[:, j][~np.isnan(values[:, j])]
        if len(data):
            means = data[rng.integers(0, len(data), size=(resamples, len(data)))].mean(axis=1)
            mean[j] = data.mean()
            low[j], high[j] = np.quantile(means, [(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2])
    return Band(label, x, mean, low, high)


def band(curve: Curve, *, resamples: int, seed: int) -> Band:
    """A Curve's study-style band at its kept points."""
    full = _band(curve.label, curve.x, curve.values, resamples=resamples, seed=seed)
    return Band(curve.label, curve.x[curve.kept], full.mean[curve.kept], full.low[curve.kept], full.high[curve.kept])


def prepare(frame: pd.DataFrame) -> pd.DataFrame:
    """Check the log holds what the study's figures are drawn from, then drop short runs."""
    statistics.check_configurations(frame)
    every = frame[frame["strategy"] == EVERY_NEW_BEST]
    if not (every["phase"] == "retrain").any():
        raise AsStudyError(
            "--as-study: the log has no retrain rows of retrain_every_new_best runs; the study drew its "
            "retrain-end curve, Experiment 2 and P(best identified) from them"
        )
    return statistics.drop_short_runs(frame, SHORT_RUN_FRACTION, per_configuration=True)
