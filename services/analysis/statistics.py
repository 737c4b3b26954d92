"""The study's statistics, rebuilt from the evaluation log alone.

Everything here reads ``evaluations.parquet`` (schema in
``services/storage/evaluation_log.py``) and nothing else, so a notebook, the report
and a reviewer all get the same numbers from the same file.

One mechanism builds every curve: a measure is turned into *events*
``(run, x, value)`` and each run's value at a grid point is the value of its
last event at or before that point (a step function). The study's coverage
rule is then applied per configuration. Quality, the offline reconstruction
of ``retrain_end``, the probability of identifying the best design and the
complexity of the best design are just different events.

Conventions (where the study's code and text differ, the choice is noted):

- A *configuration* is ``(strategy, budget_per_design)``, labelled
  ``"retrain_end @ 0.25"``; a run is one configuration and one seed.
- x is ``steps_total`` (search plus retraining: the honest cost), on
  ``points`` evenly spaced points over ``[0, total_steps]`` (the largest
  ``total_steps`` in the frame). A value is known at x when its row finished
  at or before x (the study used strictly before).
- Quality: best search fitness so far for ``single_phase``; best *retrained*
  fitness so far for every two-phase strategy (for ``successive_halving``, at
  its top rung, the full budget: ``rung_budget == 1``).
- Coverage: a point is kept where at least ``coverage`` of the
  configuration's runs have a value; means there are over the runs that do.
- Bands: percentile bootstrap of the mean over seeds at ``(1-c)/2`` and
  ``(1+c)/2``. The default ``confidence=0.95`` matches the paper's text; the
  study's code used the 5% and 95% quantiles, i.e. ``confidence=0.90``.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from coopt.services.analysis import LOG_NAME
from coopt.strategies.budget import (
    STRATEGY_NAMES,
    RetrainEnd,
    RetrainEveryNewBest,
    SinglePhase,
    configuration_label,
    on_quality_curve,
    quality_phase,
)

# The strategies the analysis singles out, by the names the log holds (the registry's).
SINGLE_PHASE, RETRAIN_END, EVERY_NEW_BEST = SinglePhase.name, RetrainEnd.name, RetrainEveryNewBest.name

# The columns the analysis reads; the JSON columns (design, controller) are
# large and never needed, so the report loads only these.
ANALYSIS_COLUMNS = (
    "run_id",
    "problem",
    "strategy",
    "budget_per_design",
    "knob",
    "seed",
    "total_steps",
    "phase",
    "design_id",
    "complexity",
    "steps",
    "search_steps_total",
    "steps_total",
    "fitness",
    "best_fitness",
    "is_new_best",
)


# Read when present (logs written before they existed lack them).
OPTIONAL_COLUMNS = ("retrain_seed", "rung", "rung_budget", "stopped_early")
# The workers' timeline: where and when each task ran.
TIMELINE_COLUMNS = ("node_id", "worker", "started_at", "finished_at")


@dataclass(frozen=True)
class Curve:
    """One configuration's per-seed step functions on a shared grid.

    ``values[i, j]`` is seed ``seeds[i]``'s value at ``x[j]`` (NaN before its
    first event); ``kept[j]`` says whether ``x[j]`` passes the coverage rule.
    ``reconstructed`` marks the offline retrain-end curve built from
    ``retrain_every_new_best`` runs.
    """

    label: str
    strategy: str
    budget_per_design: float
    reconstructed: bool
    seeds: np.ndarray
    x: np.ndarray
    values: np.ndarray
    kept: np.ndarray


@dataclass(frozen=True)
class Band:
    """A mean over seeds with its bootstrap band, at the kept points only."""

    label: str
    x: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray


# --------------------------------------------------------------------- loading


def load(experiment_dir: str | Path, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read an experiment's evaluation log (all columns unless told which)."""
    path = Path(experiment_dir) / LOG_NAME
    return pd.read_parquet(path, columns=None if columns is None else list(columns))


def reconstructed_label(budget_per_design: float) -> str:
    """Name of the offline retrain-end curve, saying which runs it comes from."""
    source = configuration_label(EVERY_NEW_BEST, budget_per_design)
    return f"{RETRAIN_END} (reconstructed from {source})"


def drop_short_runs(frame: pd.DataFrame, fraction: float = 0.95, *, per_configuration: bool = False) -> pd.DataFrame:
    """Drop runs whose final ``steps_total`` is below ``fraction`` x the mean of all
    runs (or, ``per_configuration``, of the runs of their own configuration).

    The study's guard against crashed runs. It compared search steps; here the
    final ``steps_total`` (the ledger) is used, because a complete
    ``retrain_every_new_best`` run legitimately ends its search early.
    """
    final = frame.groupby("run_id", sort=False).agg(
        steps=("steps_total", "max"), strategy=("strategy", "first"), budget=("budget_per_design", "first")
    )
    mean = (
        final.groupby(["strategy", "budget"])["steps"].transform("mean") if per_configuration else final["steps"].mean()
    )
    return frame[frame["run_id"].isin(final.index[final["steps"] >= fraction * mean])]


# ------------------------------------------------------------- the mechanism


def _grid(frame: pd.DataFrame, points: int) -> np.ndarray:
    """The shared x grid: ``points`` points over ``[0, max total_steps]``."""
    if frame.empty:
        raise ValueError("the evaluation log has no rows")
    if points < 2:
        raise ValueError(f"points must be at least 2, got {points}")
    return np.linspace(0.0, float(frame["total_steps"].max()), points)


def step_matrix(
    codes: np.ndarray, xs: np.ndarray, values: np.ndarray, n_runs: int, grid: np.ndarray, *, strict: bool = False
) -> np.ndarray:
    """``out[r, j]`` = value of run r's last event with ``x <= grid[j]`` (``x < grid[j]``
    when ``strict``, as the study's code compared), else NaN.

    Vectorised with one ``searchsorted`` over a combined (run, x) integer key.
    Events with equal x keep their given (canonical) order, so the later row
    wins, as it would when reading the log top to bottom.
    """
    if len(codes) == 0:
        return np.full((n_runs, len(grid)), np.nan)
    xs = xs.astype(np.int64)
    order = np.lexsort((xs, codes))
    codes, xs, values = codes[order], xs[order], values[order].astype(float)
    # x is an integer step count: x < g exactly when x <= ceil(g) - 1
    limits = (np.ceil(grid) - 1 if strict else np.floor(grid)).astype(np.int64)
    scale = max(int(xs.max()), int(limits.max()), 0) + 1
    run = np.arange(n_runs, dtype=np.int64)[:, None]
    position = np.searchsorted(codes * scale + xs, run * scale + limits[None, :], side="right") - 1
    safe = np.clip(position, 0, None)
    return np.where((position >= 0) & (codes[safe] == run), values[safe], np.nan)


def _runs(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per run (index run_id): strategy, budget, seed, label, reconstructed."""
    runs = frame.groupby("run_id", sort=False)[["strategy", "budget_per_design", "seed"]].first()
    runs["label"] = [configuration_label(s, b) for s, b in zip(runs["strategy"], runs["budget_per_design"])]
    runs["reconstructed"] = False
    return runs


def configuration_order(strategy: str, reconstructed: bool, budget_per_design: float) -> tuple:
    """Display order: study's strategy order (the registry's; unknown ones after), the
    reconstruction right after real retrain_end, budget descending."""
    rank = STRATEGY_NAMES.index(strategy) if strategy in STRATEGY_NAMES else len(STRATEGY_NAMES)
    return rank, strategy, reconstructed, -budget_per_design


def _display_order(runs: pd.DataFrame) -> pd.DataFrame:
    """Sort runs by configuration, then seed, so outputs come in a stable order."""
    keys = [
        (*configuration_order(strategy, reconstructed, budget), seed, run)
        for strategy, reconstructed, budget, seed, run in zip(
            runs["strategy"], runs["reconstructed"], runs["budget_per_design"], runs["seed"], runs.index
        )
    ]
    return runs.iloc[sorted(range(len(runs)), key=keys.__getitem__)]


def _curves_from_events(runs: pd.DataFrame, events: pd.DataFrame, grid: np.ndarray, coverage: float) -> list[Curve]:
    """Turn events ``(run_id, x, value)`` into one Curve per configuration."""
    if not 0.0 <= coverage <= 1.0:
        raise ValueError(f"coverage must be in [0, 1], got {coverage}")
    runs = _display_order(runs)
    codes = runs.index.get_indexer(events["run_id"])
    ours = codes >= 0
    matrix = step_matrix(codes[ours], events["x"].to_numpy()[ours], events["value"].to_numpy()[ours], len(runs), grid)
    curves = []
    for label, rows in runs.groupby("label", sort=False).indices.items():
        values = matrix[rows]
        present = (~np.isnan(values)).sum(axis=0)
        first = runs.iloc[rows[0]]
        curves.append(
            Curve(
                label=label,
                strategy=first["strategy"],
                budget_per_design=float(first["budget_per_design"]),
                reconstructed=bool(first["reconstructed"]),
                seeds=runs["seed"].to_numpy()[rows],
                x=grid,
                values=values,
                kept=(present > 0) & (present >= coverage * len(rows) - 1e-9),
            )
        )
    return curves


def _events(rows: pd.DataFrame, x: str, value: str) -> pd.DataFrame:
    """Select and rename the event columns, keeping the rows' order."""
    return pd.DataFrame({"run_id": rows["run_id"].to_numpy(), "x": rows[x].to_numpy(), "value": rows[value].to_numpy()})


def check_configurations(frame: pd.DataFrame) -> None:
    """Refuse logs where one configuration label would pool unlike runs.

    A configuration is (strategy, budget_per_design); runs of different
    problems, or reduced on different knobs, must not be averaged together.
    At full budget the knob changes nothing, so it is not checked there.
    """
    keys = ["strategy", "budget_per_design"]
    reduced = frame["budget_per_design"] < 1.0
    # only the columns checked: selecting the reduced rows of the whole frame copied every column
    checks = (("problem", frame[[*keys, "problem"]]), ("knob", frame.loc[reduced, [*keys, "knob"]]))
    for column, rows in checks:
        kinds = rows.groupby(keys)[column].nunique()
        mixed = [configuration_label(strategy, budget) for strategy, budget in kinds.index[kinds > 1]]
        if mixed:
            raise ValueError(
                f"{', '.join(mixed)}: runs with different {column} values would be pooled; "
                f"filter the frame to one {column} first"
            )


def _prepare(frame: pd.DataFrame, short_run_fraction: float | None) -> pd.DataFrame:
    """Checks and the optional short-run filter shared by all curve builders."""
    check_configurations(frame)
    return frame if short_run_fraction is None else drop_short_runs(frame, short_run_fraction)


# ------------------------------------------------------------------ measures


def quality_rows(frame: pd.DataFrame) -> pd.Series:
    """Which rows are on their run's quality curve (``on_quality_curve``): search rows for single
    phase, retrain rows at the full budget otherwise (successive_halving's top rung; its lower
    rungs are not a quality). A log written before rungs existed has no ``rung_budget``: its
    retrains were all at the full budget."""
    strategies = frame["strategy"]
    quality_from = strategies.map({name: quality_phase(name) for name in strategies.unique()})
    rung_budget = frame["rung_budget"] if "rung_budget" in frame else 1.0
    return pd.Series(on_quality_curve(quality_from, frame["phase"], rung_budget), index=frame.index, dtype=bool)


def best_designs(frame: pd.DataFrame) -> pd.DataFrame:
    """Each configuration's best quality row (its first, where several tie), in the report's
    configuration order: what each configuration found, as ``coopt render`` draws it."""
    candidates = frame[quality_rows(frame)]
    best = candidates.loc[candidates.groupby(["strategy", "budget_per_design"], sort=False)["fitness"].idxmax()]
    order = sorted(
        range(len(best)),
        key=lambda i: configuration_order(best["strategy"].iloc[i], False, float(best["budget_per_design"].iloc[i])),
    )
    return best.iloc[order]


def search_new_bests(frame: pd.DataFrame, run_id: str) -> pd.DataFrame:
    """The designs ``run_id``'s search took for its best as it went (its new-best search rows, in
    order): the rows :func:`complexity_curves` follows, one run's way to Experiment 3's answer."""
    rows = frame[(frame["run_id"] == run_id) & (frame["phase"] == "search")]
    return rows[rows["is_new_best"].astype(bool)]


def _quality_events(frame: pd.DataFrame) -> pd.DataFrame:
    """Best-so-far quality: the best fitness so far of the rows on the quality curve."""
    return _events(frame[quality_rows(frame)], "steps_total", "best_fitness")


def _reconstructed_events(frame: pd.DataFrame) -> pd.DataFrame:
    """The study's offline retrain-end curve from retrain_every_new_best runs.

    A retrain_end run that stopped searching after the latest new-best search
    row would then pay one full retrain of that design: its quality is known at
    ``search_steps_total + retrain steps`` and equals that design's retrained
    fitness (not the best retrained so far, which the study's code used). A
    new best without a retrain row (budget ran out) gives no event.

    The curve ends where a retrain_end run would have finished one design more
    than its source run searched (the source's search steps + one more design
    + one retrain): the source paid for its retrains out of the same total, so
    it searched less than a retrain_end run would have, and what that run
    would have found afterwards is unknown (NaN), not the last value held.
    The study's source runs did not pay for retraining and always searched
    the whole budget, so its reconstruction reached the end of the x axis.
    """
    runs = frame[frame["strategy"] == EVERY_NEW_BEST]
    new_best = runs[(runs["phase"] == "search") & runs["is_new_best"].astype(bool)]
    retrains = runs.loc[runs["phase"] == "retrain", ["run_id", "design_id", "steps", "fitness"]]
    joined = new_best[["run_id", "design_id", "search_steps_total"]].merge(
        retrains, on=["run_id", "design_id"], how="inner", validate="one_to_one"
    )
    joined["x"] = joined["search_steps_total"] + joined["steps"]
    search = runs[runs["phase"] == "search"].groupby("run_id", sort=False)
    retrain_cost = retrains.groupby("run_id", sort=False)["steps"].max()
    unknown_from = search["search_steps_total"].max() + search["steps"].last() + retrain_cost
    ends = pd.DataFrame({"x": unknown_from.loc[retrain_cost.index], "value": np.nan})
    ends = ends.rename_axis("run_id").reset_index()
    return pd.concat([_events(joined, "x", "fitness"), ends[["run_id", "x", "value"]]], ignore_index=True)


def curves(
    frame: pd.DataFrame,
    *,
    points: int = 100,
    coverage: float = 0.75,
    reconstruct_retrain_end: bool = False,
    short_run_fraction: float | None = None,
) -> list[Curve]:
    """Best-so-far quality against steps, one Curve per configuration.

    With ``reconstruct_retrain_end`` each ``retrain_every_new_best``
    configuration also yields a reconstructed retrain-end Curve from the same
    runs (so it pairs seed by seed with its source). ``short_run_fraction``
    (the study used 0.95) drops crashed runs first, see ``drop_short_runs``.
    """
    frame = _prepare(frame, short_run_fraction)
    grid = _grid(frame, points)
    runs = _runs(frame)
    result = _curves_from_events(runs, _quality_events(frame), grid, coverage)
    if reconstruct_retrain_end:
        source = runs[runs["strategy"] == EVERY_NEW_BEST].copy()
        source["label"] = [reconstructed_label(b) for b in source["budget_per_design"]]
        source["strategy"] = RETRAIN_END
        source["reconstructed"] = True
        result += _curves_from_events(source, _reconstructed_events(frame), grid, coverage)
    return sorted(result, key=lambda c: configuration_order(c.strategy, c.reconstructed, c.budget_per_design))


def p_best_identified(
    frame: pd.DataFrame,
    *,
    points: int = 100,
    coverage: float = 0.75,
    short_run_fraction: float | None = None,
) -> list[Curve]:
    """Per seed and x: is the last retrained design the best retrained so far?

    Values are 1.0 or 0.0 (NaN before the first retrain); the Band of a Curve
    is the probability over seeds. Only ``retrain_every_new_best`` runs retrain
    more than once, so only they are measured. Seeds are taken from the log,
    so the study's off-by-one (one seed always counted as 0) does not occur.
    """
    frame = _prepare(frame, short_run_fraction)
    grid = _grid(frame, points)
    every = frame[frame["strategy"] == EVERY_NEW_BEST]
    retrains = every[every["phase"] == "retrain"]
    retrains = retrains.assign(identified=(retrains["fitness"] == retrains["best_fitness"]).astype(float))
    return _curves_from_events(_runs(every), _events(retrains, "steps_total", "identified"), grid, coverage)


def complexity_curves(
    frame: pd.DataFrame,
    *,
    points: int = 100,
    coverage: float = 0.75,
    short_run_fraction: float | None = None,
) -> list[Curve]:
    """Complexity of the best design found by search so far (Experiment 3).

    Uses the new-best search rows of every strategy: for two-phase strategies
    that is the design the search currently believes best, as in the study.
    """
    frame = _prepare(frame, short_run_fraction)
    grid = _grid(frame, points)
    rows = frame[(frame["phase"] == "search") & frame["is_new_best"].astype(bool)]
    rows = rows.assign(complexity=pd.to_numeric(rows["complexity"]).astype(float))
    return _curves_from_events(_runs(frame), _events(rows, "steps_total", "complexity"), grid, coverage)


# ---------------------------------------------------------------- bootstrap


def _check_bootstrap(confidence: float, resamples: int) -> tuple[float, float]:
    """Validate bootstrap settings; return the two percentile levels."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if resamples < 1:
        raise ValueError(f"resamples must be at least 1, got {resamples}")
    return (1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0


@lru_cache(maxsize=32)
def _resample_counts(seed: int, sizes: tuple[int, ...], resamples: int) -> tuple[tuple[np.ndarray, ...], dict]:
    """How often each of n seeds is drawn in each resample (resamples x n), for
    each n of ``sizes`` in turn, drawn from one generator seeded ``seed``; and
    that generator's state after them.

    Counts instead of indices turn every resampled mean into a matrix product.
    Cached (read-only) because the draws depend on nothing else: a report
    draws the same counts for every band and every pair of configurations of
    60 seeds, and drawing them again was most of its time at paper scale.
    The draws of ``sizes[:-1]`` are that prefix's, cached, and the last one
    continues from its state, so a pair's first draw is the band's. 32
    entries hold a report's draws for up to five seed counts (configurations
    with fewer finals): the empty prefix, each count alone and each pair; at
    60 seeds and 2,000 resamples a draw is 1 MB.
    """
    if not sizes:
        return (), np.random.default_rng(seed).bit_generator.state
    earlier, state = _resample_counts(seed, sizes[:-1], resamples)
    rng = np.random.default_rng(seed)
    rng.bit_generator.state = state
    n = sizes[-1]
    counts = rng.multinomial(n, np.full(n, 1.0 / n), size=resamples).astype(float) if n else np.zeros((resamples, 0))
    counts.setflags(write=False)
    return (*earlier, counts), rng.bit_generator.state


def _weighted_means(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """NaN-aware mean over seeds for each resample: (resamples x points)."""
    present = ~np.isnan(values)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (counts @ np.where(present, values, 0.0)) / (counts @ present)


def _percentiles(samples: np.ndarray, levels: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Low and high percentiles over resamples (resamples x points), leaving out the
    resamples that drew no seed with data, NaN where none did.

    ``np.nanquantile`` over an axis goes point by point in Python; points where
    every resample has a mean (nearly all) take ``np.quantile`` at once, which
    computes the same numbers."""
    if samples.shape[-1] == 0:  # no point to draw (nothing passes the coverage rule)
        return np.empty(0), np.empty(0)
    result = np.empty((2, samples.shape[1]))
    complete = ~np.isnan(samples).any(axis=0)
    result[:, complete] = np.quantile(samples[:, complete], levels, axis=0)
    if not complete.all():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result[:, ~complete] = np.nanquantile(samples[:, ~complete], levels, axis=0)
    return result[0], result[1]


def _nanmean(values: np.ndarray) -> np.ndarray:
    """Mean over seeds (axis 0) ignoring NaN, NaN where no seed has data."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values, axis=0)


def bootstrap_band(
    values: np.ndarray, *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds and its percentile bootstrap band, per point.

    ``values`` is seeds x points (a 1-D array is one point). NaN entries are
    seeds without data at that point: each resample draws from all seeds and
    averages the drawn seeds that have data. Reproducible for a given ``seed``.
    """
    levels = _check_bootstrap(confidence, resamples)
    values = np.asarray(values, dtype=float)
    values = values[:, None] if values.ndim == 1 else values
    (counts,), _ = _resample_counts(seed, (values.shape[0],), resamples)
    low, high = _percentiles(_weighted_means(values, counts), levels)
    return _nanmean(values), low, high


def bootstrap_difference(
    a: np.ndarray,
    b: np.ndarray,
    *,
    paired: bool,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Difference of means ``mean(a) - mean(b)`` per point with its band.

    Paired: the same seed rows of a and b are drawn together (a and b must be
    aligned by seed), which removes the seed-to-seed variance they share.
    Unpaired: a's and b's seeds are resampled independently.
    """
    levels = _check_bootstrap(confidence, resamples)
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if paired and a.shape != b.shape:
        raise ValueError(f"paired arrays must have the same shape, got {a.shape} and {b.shape}")
    if paired:
        (counts_a,), _ = _resample_counts(seed, (a.shape[0],), resamples)
        counts_b = counts_a
    else:
        (counts_a, counts_b), _ = _resample_counts(seed, (a.shape[0], b.shape[0]), resamples)
    samples = _weighted_means(a, counts_a) - _weighted_means(b, counts_b)
    low, high = _percentiles(samples, levels)
    return _nanmean(a) - _nanmean(b), low, high


def band(curve: Curve, *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0) -> Band:
    """A Curve's mean and bootstrap band at its kept points."""
    mean, low, high = bootstrap_band(curve.values[:, curve.kept], confidence=confidence, resamples=resamples, seed=seed)
    return Band(curve.label, curve.x[curve.kept], mean, low, high)


# ------------------------------------------------------------- experiment 2


def _partner(new_best: Curve, candidates: Sequence[Curve]) -> Curve | None:
    """The retrain_end curve to compare with: reconstructed if present, else real."""
    ends = [c for c in candidates if c.strategy == RETRAIN_END and c.budget_per_design == new_best.budget_per_design]
    ends.sort(key=lambda c: not c.reconstructed)
    return ends[0] if ends else None


def _seeds_align(a: Curve, b: Curve) -> bool:
    """Seeds can be paired when both curves hold the same unique seeds."""
    return np.array_equal(a.seeds, b.seeds) and len(np.unique(a.seeds)) == len(a.seeds)


def difference(
    minuend: Curve, subtrahend: Curve, *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> Band:
    """``minuend - subtrahend`` at equal steps, where both pass coverage.

    Seeds are paired when both curves have the same seeds (a reconstructed
    curve and its source always do), else resampled independently; the
    label says which.
    """
    if not np.array_equal(minuend.x, subtrahend.x):
        raise ValueError("curves must share one x grid (build them from one frame)")
    kept = minuend.kept & subtrahend.kept
    paired = _seeds_align(minuend, subtrahend)
    mean, low, high = bootstrap_difference(
        minuend.values[:, kept],
        subtrahend.values[:, kept],
        paired=paired,
        confidence=confidence,
        resamples=resamples,
        seed=seed,
    )
    kind = f"reconstructed {RETRAIN_END}" if subtrahend.reconstructed else RETRAIN_END
    label = f"@ {minuend.budget_per_design:g} vs {kind} ({'paired' if paired else 'independent'})"
    return Band(label, minuend.x[kept], mean, low, high)


def every_new_best_minus_end(
    quality: Sequence[Curve], *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> list[Band]:
    """Experiment 2: retrain_every_new_best minus retrain_end, per budget.

    ``quality`` is the output of ``curves``. The retrain_end side is the
    reconstructed curve when ``curves`` built one (the study's comparison,
    available at every x), otherwise real retrain_end runs of the same budget
    (whose quality exists only once they retrain, at the end). Budgets with
    no partner are left out.
    """
    result = []
    for curve in quality:
        partner = _partner(curve, quality) if curve.strategy == EVERY_NEW_BEST else None
        if partner is not None:
            result.append(difference(curve, partner, confidence=confidence, resamples=resamples, seed=seed))
    return result


# ------------------------------------------------- final values and summary


def final_index(curve: Curve) -> int:
    """The grid index a curve's final values are read at: its last kept point
    (x = total_steps, except for a reconstruction that ends earlier); the last
    point when nothing is kept."""
    kept = np.flatnonzero(curve.kept)
    return int(kept[-1]) if len(kept) else len(curve.x) - 1


def final_values(curve: Curve) -> np.ndarray:
    """Each seed's value at the curve's final point (see ``final_index``), NaN if none."""
    return curve.values[:, final_index(curve)]


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, *, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y) + 0.5 P(X = Y), i.e. Mann-Whitney U / (n m), with its band.

    As in rliable: x and y are resampled independently; each resampled U is
    ``counts_x @ S @ counts_y`` over the pairwise score matrix S. NaNs are
    dropped; an empty side gives NaN.
    """
    levels = _check_bootstrap(confidence, resamples)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    x, y = x[~np.isnan(x)], y[~np.isnan(y)]
    if len(x) == 0 or len(y) == 0:
        return (float("nan"),) * 3
    scores = (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])
    (counts_x, counts_y), _ = _resample_counts(seed, (len(x), len(y)), resamples)
    samples = ((counts_x @ scores) * counts_y).sum(axis=1) / (len(x) * len(y))
    low, high = np.quantile(samples, levels)
    return float(scores.mean()), float(low), float(high)


def _accounting(frame: pd.DataFrame) -> pd.DataFrame:
    """Per-configuration means over runs of designs evaluated and steps spent."""
    search = frame["phase"] == "search"
    per_run = (
        pd.DataFrame(
            {
                "run_id": frame["run_id"],
                "designs": search.astype(int),
                "search_steps": frame["steps"].where(search, 0),
                "retrain_steps": frame["steps"].where(~search, 0),
            }
        )
        .groupby("run_id", sort=False)
        .sum()
    )
    labels = _runs(frame)["label"]
    means = per_run.groupby(labels.reindex(per_run.index).to_numpy()).mean()
    return means.rename(
        columns={
            "designs": "designs_per_run",
            "search_steps": "search_steps_per_run",
            "retrain_steps": "retrain_steps_per_run",
        }
    )


def improvement_column(label: str) -> str:
    """Name of the summary column holding P(row configuration > ``label``)."""
    return f"P(> {label})"


def summary(
    frame: pd.DataFrame,
    quality: Sequence[Curve],
    *,
    confidence: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per configuration of ``quality`` (the output of ``curves``).

    Final quality is the value at ``final_steps``: x = total_steps, or the last
    kept point of a reconstruction that ends earlier (mean and band over runs);
    ``designs_per_run`` counts search rows; step columns are per-run means.
    Reconstructed configurations have no rows of their own, so their
    accounting columns are NaN. For every other configuration L the columns
    ``P(> L)``, ``P(> L) low``, ``P(> L) high`` hold the probability that a
    run of this row's configuration ends better than one of L.
    """
    accounting = _accounting(frame)
    finals = {c.label: final_values(c) for c in quality}
    rows = []
    for curve in quality:
        mean, low, high = bootstrap_band(finals[curve.label], confidence=confidence, resamples=resamples, seed=seed)
        row = {
            "configuration": curve.label,
            "strategy": curve.strategy,
            "budget_per_design": curve.budget_per_design,
            "reconstructed": curve.reconstructed,
            "runs": len(curve.seeds),
            "runs_with_final": int((~np.isnan(finals[curve.label])).sum()),
            "final_steps": float(curve.x[final_index(curve)]),
            "final_mean": mean[0],
            "final_low": low[0],
            "final_high": high[0],
        }
        source = None if curve.reconstructed else accounting.loc[curve.label]
        for column in accounting.columns:
            row[column] = float("nan") if source is None else float(source[column])
        for other in quality:
            estimate = (float("nan"),) * 3
            if other.label != curve.label:
                estimate = probability_of_improvement(
                    finals[curve.label], finals[other.label], confidence=confidence, resamples=resamples, seed=seed
                )
            name = improvement_column(other.label)
            row[name], row[f"{name} low"], row[f"{name} high"] = estimate
        rows.append(row)
    return pd.DataFrame(rows).set_index("configuration")


# ------------------------------------------------------------------ workers


@dataclass(frozen=True)
class WorkerBusy:
    """How busy each worker was: ``table`` (index worker) holds its node, tasks,
    busy seconds and busy fraction; ``start`` / ``span`` are the dispatch span
    (first task started to last task finished, over every worker) in epoch
    seconds. Empty when the log has no timestamps."""

    table: pd.DataFrame
    start: float
    span: float


def worker_busy(frame: pd.DataFrame) -> WorkerBusy:
    """Per worker: its tasks' time (``started_at`` to ``finished_at``) over the dispatch span.

    The span is shared by all workers, so a worker that joined late or sat idle
    waiting for a generation to finish shows it as a lower fraction; rows
    without timestamps (stored before they existed) are left out. Times are
    the workers' own clocks, so on a cluster they are as close as the nodes'
    clocks are.
    """
    missing = [c for c in TIMELINE_COLUMNS if c not in frame]
    timed = frame.iloc[:0] if missing else frame.dropna(subset=["started_at", "finished_at"])
    if timed.empty:
        empty = pd.DataFrame(columns=["node_id", "tasks", "busy_s", "busy_fraction"], index=pd.Index([], name="worker"))
        return WorkerBusy(empty, float("nan"), 0.0)
    start, end = float(timed["started_at"].min()), float(timed["finished_at"].max())
    span = max(end - start, 1e-9)
    table = (
        timed.assign(busy_s=timed["finished_at"] - timed["started_at"])
        .groupby("worker", sort=True)
        .agg(node_id=("node_id", "first"), tasks=("busy_s", "size"), busy_s=("busy_s", "sum"))
    )
    table["busy_fraction"] = table["busy_s"] / span
    order = sorted(table.index, key=lambda w: (table.at[w, "node_id"], _natural(w)))
    return WorkerBusy(table.loc[order], start, span)


def _natural(name: str) -> tuple:
    """Sort key that puts worker-2 before worker-10."""
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name))
