"""Paper-style figures and summary tables, from an experiment's Parquet log.

``write_report(experiment_dir)`` reads ``experiment_dir/evaluations.parquet``
and writes, into ``experiment_dir/figures/``:

- ``best_so_far.<fmt>`` (Experiment 1): best-so-far quality against steps
  including retraining, every configuration (and, when asked, the
  reconstructed retrain_end curves);
- ``every_new_best_minus_end.<fmt>`` (Experiment 2): retrain_every_new_best
  minus retrain_end at equal steps, per budget per design;
- ``p_best_identified.<fmt>``: probability that the last retrained design is
  the best retrained so far (retrain_every_new_best runs);
- ``complexity.<fmt>`` (Experiment 3): complexity of the best design so far;
- ``workers.<fmt>``: the workers' timeline, one bar per task per worker,
  grouped by node, from the rows' ``started_at`` / ``finished_at``;
- ``designs.<fmt>`` (Experiment 3, seen), only when the caller hands in
  ``stills``: a still of the best design of each configuration, and of the
  designs one run's search took for its best as it went, each with its
  fitness and complexity;

and ``summary.md`` / ``summary.csv`` in ``experiment_dir`` (the summary also
gives each worker's busy fraction: its tasks' time over the dispatch span). A figure whose
comparison does not exist in the experiment (no retrain_every_new_best runs,
or no retrain_end partner) is still written, as an empty figure saying why,
so the set of files is always the same; ``summary.md`` says so too.

Every curve is a mean over seeds with a shaded percentile-bootstrap band; see
``services/analysis/statistics.py`` for the definitions.

``as_study=True`` (``coopt report --as-study``) draws the same four figures
and the summary the way the study's ``src/plot_src.py`` computed them
(``services/analysis/as_study.py``), into ``experiment_dir/as_study/``, every title
saying so; coopt's own figures are left as they are.

Why ``stills`` is handed in: a still is a logged design replayed with its
logged controller in its problem's simulator (``services/render.py``), which
needs the spec in the experiment's store and the simulators, learners and
their system libraries; the analysis reads a Parquet log anywhere and imports
nothing of the service. So the report picks the rows and lays the figure out,
and its caller (``coopt report --designs``, ``coopt.report(designs=True)``)
hands in the function that draws a row. It is asked for, not drawn by default:
a replay costs a simulated episode per design (seconds for a long gym-rem 3D
episode), which every report would otherwise pay, the server's live ones too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from matplotlib import pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from coopt.services.analysis import FIGURES_FOLDER, LOG_NAME, SUMMARY_NAME, SUMMARY_TABLE_NAME, statistics  # noqa: E402
from coopt.services.analysis import as_study as study  # noqa: E402
from coopt.services.analysis.figures import (  # noqa: E402
    BEST_SO_FAR,
    COMPLEXITY,
    DESIGNS,
    EVERY_NEW_BEST_MINUS_END,
    P_BEST_IDENTIFIED,
    WORKERS,
)
from coopt.services.analysis.statistics import Band, Curve  # noqa: E402
from coopt.strategies.budget import configuration_label  # noqa: E402

POINTS = 100
STEPS_LABEL = "steps (search + retraining)"
AS_STUDY_DIR = "as_study"
LINESTYLES = {
    statistics.SINGLE_PHASE: "-",
    statistics.RETRAIN_END: "--",
    statistics.EVERY_NEW_BEST: "-.",
}
RECONSTRUCTED_LINESTYLE = ":"
NEW_BESTS_SHOWN = 6  # of one run's new bests, evenly along its search, the first and the last among them

# Log rows (with run_id, design_id and phase) -> each row's design replayed, its last frame (H x W x 3 uint8).
Stills = Callable[[pd.DataFrame], Sequence[np.ndarray]]


class ReportError(ValueError):
    """The experiment directory or the report options cannot make a report."""


@dataclass(frozen=True)
class _Analysis:
    """Everything the figures and tables need, computed once."""

    quality: list[Curve]
    quality_bands: list[Band]
    differences: list[Band]
    p_best: list[Band]
    complexity: list[Band]
    table: pd.DataFrame
    dropped_runs: list[str]


@dataclass(frozen=True)
class _Settings:
    """The report's options, carried as one value into the summary."""

    confidence: float
    resamples: int
    coverage: float
    reconstruct_retrain_end: bool
    seed: int
    short_run_fraction: float | None
    as_study: bool = False


# ------------------------------------------------------------------ inputs


def _check_formats(formats: Sequence[str] | str) -> list[str]:
    """Normalise formats ("png,svg" or a sequence) and check matplotlib writes them."""
    names = formats.split(",") if isinstance(formats, str) else list(formats)
    names = [name.strip().lower().lstrip(".") for name in names if name.strip()]
    supported = FigureCanvasBase.get_supported_filetypes()
    unknown = [name for name in names if name not in supported]
    if not names or unknown:
        raise ReportError(
            f"unsupported figure format(s) {unknown or names!r}; choose from {', '.join(sorted(supported))}"
        )
    return names


def _read_log(experiment_dir: Path) -> pd.DataFrame:
    """Load the columns the analysis needs, with errors that name the file."""
    path = experiment_dir / LOG_NAME
    if not path.is_file():
        raise ReportError(f"no evaluation log: {path} does not exist")
    try:
        names = pq.read_schema(path).names
    except (pa.ArrowException, OSError) as error:
        raise ReportError(f"{path} is not a readable Parquet file: {error}") from error
    missing = [column for column in statistics.ANALYSIS_COLUMNS if column not in names]
    if missing:
        raise ReportError(f"{path} lacks column(s) {', '.join(missing)}; see services/storage/evaluation_log.py")
    optional = [column for column in (*statistics.OPTIONAL_COLUMNS, *statistics.TIMELINE_COLUMNS) if column in names]
    frame = statistics.load(experiment_dir, columns=[*statistics.ANALYSIS_COLUMNS, *optional])
    if frame.empty:
        raise ReportError(f"{path} has no rows: nothing to report")
    return frame


# ---------------------------------------------------------------- analysis


def _analyse(frame: pd.DataFrame, settings: _Settings) -> _Analysis:
    """Run every statistic of the report on one (filtered) frame."""
    kept = (
        frame if settings.short_run_fraction is None else statistics.drop_short_runs(frame, settings.short_run_fraction)
    )
    dropped = sorted(set(frame["run_id"].unique()) - set(kept["run_id"].unique()))
    grid = {"points": POINTS, "coverage": settings.coverage}
    boot = {"confidence": settings.confidence, "resamples": settings.resamples, "seed": settings.seed}
    quality = statistics.curves(kept, reconstruct_retrain_end=settings.reconstruct_retrain_end, **grid)
    return _Analysis(
        quality=quality,
        quality_bands=[statistics.band(c, **boot) for c in quality],
        differences=statistics.every_new_best_minus_end(quality, **boot),
        p_best=[statistics.band(c, **boot) for c in statistics.p_best_identified(kept, **grid)],
        complexity=[statistics.band(c, **boot) for c in statistics.complexity_curves(kept, **grid)],
        table=statistics.summary(kept, quality, **boot),
        dropped_runs=dropped,
    )


def _analyse_as_study(frame: pd.DataFrame, settings: _Settings) -> _Analysis:
    """The same statistics computed as the study's plot_src.py did (services/analysis/as_study.py)."""
    kept = study.prepare(frame)
    boot = {"resamples": settings.resamples, "seed": settings.seed}
    quality = study.quality_curves(kept)
    return _Analysis(
        quality=quality,
        quality_bands=[study.band(c, **boot) for c in quality],
        differences=study.every_new_best_minus_end(kept, **boot),
        p_best=study.p_best_identified(kept, **boot),
        complexity=[study.band(c, **boot) for c in study.complexity_curves(kept)],
        table=statistics.summary(kept, quality, confidence=study.CONFIDENCE, **boot),
        dropped_runs=sorted(set(frame["run_id"].unique()) - set(kept["run_id"].unique())),
    )


# ----------------------------------------------------------------- figures


def _colours(labels: Sequence[str]) -> dict[str, tuple]:
    """One colour per configuration, the same in every figure."""
    palette = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")
    return {label: palette(i % palette.N) for i, label in enumerate(labels)}


def _linestyle(curve: Curve) -> str:
    """Line style says the strategy; dotted marks a reconstruction."""
    return RECONSTRUCTED_LINESTYLE if curve.reconstructed else LINESTYLES.get(curve.strategy, "-")


def _plot_bands(ax: Axes, bands: Sequence[Band], styles: Sequence[dict]) -> None:
    """Mean line and shaded band per Band, as in the study's figures."""
    for band, style in zip(bands, styles):
        markevery = max(1, len(band.x) // 10)
        ax.plot(band.x, band.mean, label=band.label, marker="o", markersize=3, markevery=markevery, **style)
        ax.fill_between(band.x, band.low, band.high, alpha=0.15, color=style.get("color"), linewidth=0)
        if len(band.x) == 1:  # a real retrain_end curve exists only at its end: show its band as a bar
            whiskers = [band.mean - band.low, band.high - band.mean]
            ax.errorbar(band.x, band.mean, yerr=whiskers, color=style.get("color"), capsize=3, linestyle="none")


def _figure(title: str, ylabel: str, xlabel: str, confidence: float, total_steps: float) -> tuple[Figure, Axes]:
    """A figure with the report's common axes (x over the whole budget), labels and band caption."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.set_xlim(0.0, total_steps)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}\nmean over seeds, band: {confidence:.0%} bootstrap interval of the mean", fontsize=10)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    ax.grid(alpha=0.3)
    return fig, ax


def _finish(fig: Figure, ax: Axes, empty_reason: str | None, legend_title: str) -> Figure:
    """Legend outside the axes, or the explanation of why there is nothing to draw."""
    if empty_reason is not None:
        ax.text(0.5, 0.5, empty_reason, ha="center", va="center", wrap=True, transform=ax.transAxes)
    else:
        ax.legend(title=legend_title, fontsize=8, title_fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def _configuration_figure(
    text: tuple[str, str],
    ylabel: str,
    bands: Sequence[Band],
    quality: Sequence[Curve],
    colours: dict,
    confidence: float,
) -> Figure:
    """Bands styled by their configuration (colour) and strategy (line style)."""
    fig, ax = _figure(text[0], ylabel, text[1], confidence, quality[0].x[-1])
    by_label = {c.label: c for c in quality}
    styles = [{"color": colours[b.label], "linestyle": _linestyle(by_label[b.label])} for b in bands]
    _plot_bands(ax, bands, styles)
    return _finish(fig, ax, None if bands else "no curve passes the coverage rule", "strategy @ budget per design")


def _budget_figure(
    text: tuple[str, str],
    ylabel: str,
    bands: Sequence[Band],
    empty_reason: str,
    confidence: float,
    total_steps: float,
    zero_line: bool,
) -> Figure:
    """Bands, one per budget per design, for the two-phase comparisons."""
    fig, ax = _figure(text[0], ylabel, text[1], confidence, total_steps)
    palette = plt.get_cmap("tab10")
    _plot_bands(ax, bands, [{"color": palette(i % 10)} for i in range(len(bands))])
    if zero_line:
        ax.axhline(0.0, color="black", linestyle="--", linewidth=0.8)
    return _finish(fig, ax, None if bands else empty_reason, "budget per design")


NO_DIFFERENCE = (
    "no retrain_every_new_best configuration has a retrain_end partner at the same budget\n"
    "(real retrain_end runs, or reconstruct_retrain_end / --reconstruct-retrain-end)"
)
NO_P_BEST = "no retrain_every_new_best runs: nothing is retrained more than once"


# (title, x label) of each figure, drawn coopt's way or as the study drew it
FIGURE_TEXT = {
    False: {
        BEST_SO_FAR: ("Best-so-far quality (two-phase: best retrained fitness)", STEPS_LABEL),
        EVERY_NEW_BEST_MINUS_END: ("retrain_every_new_best minus retrain_end at equal steps", STEPS_LABEL),
        P_BEST_IDENTIFIED: ("Probability that the last retrained design is the best retrained so far", STEPS_LABEL),
        COMPLEXITY: ("Complexity of the best design found by search so far", STEPS_LABEL),
    },
    True: {
        BEST_SO_FAR: (
            "As the study drew it (plot_src.py, Experiment 1): f_best; retrain end reconstructed, f_best of all retrains",
            "the study's step: search steps (retrain end: search steps + one retrain)",
        ),
        EVERY_NEW_BEST_MINUS_END: (
            "As the study drew it (plot_src.py): every new best (f_best) minus retrain end (f), missing seeds as 0",
            "every new best at search + retrain steps; retrain end at search steps + one retrain",
        ),
        P_BEST_IDENTIFIED: (
            "As the study drew it (plot_src.py): P(latest retrain is the best retrained), missing seeds as 0",
            "the study's step: search steps",
        ),
        COMPLEXITY: (
            "As the study drew it (plot_src.py, Experiment 3): complexity of the best search design so far",
            "the study's step: search steps",
        ),
    },
}


def _figures(result: _Analysis, confidence: float, as_study_text: bool) -> dict[str, Figure]:
    """The four figures of the report, by file stem."""
    colours = _colours([c.label for c in result.quality])
    total_steps = result.quality[0].x[-1]
    text = FIGURE_TEXT[as_study_text]
    return {
        BEST_SO_FAR: _configuration_figure(
            text[BEST_SO_FAR],
            "objective value (fitness)",
            result.quality_bands,
            result.quality,
            colours,
            confidence,
        ),
        EVERY_NEW_BEST_MINUS_END: _budget_figure(
            text[EVERY_NEW_BEST_MINUS_END],
            "difference in objective value\n(> 0: every new best is better)",
            result.differences,
            NO_DIFFERENCE,
            confidence,
            total_steps,
            zero_line=True,
        ),
        P_BEST_IDENTIFIED: _budget_figure(
            text[P_BEST_IDENTIFIED],
            "probability of identifying the best",
            result.p_best,
            NO_P_BEST,
            confidence,
            total_steps,
            zero_line=False,
        ),
        COMPLEXITY: _configuration_figure(
            text[COMPLEXITY],
            "complexity of best design",
            result.complexity,
            result.quality,
            colours,
            confidence,
        ),
    }


def _designs_run(frame: pd.DataFrame, best: pd.DataFrame, run: str | None) -> str:
    """The run whose new bests are shown: ``run``, or the one that found the best design of all."""
    if run is None:
        return str(best.loc[best["fitness"].idxmax(), "run_id"])
    runs = list(dict.fromkeys(frame["run_id"]))
    if run not in runs:
        raise ReportError(f"designs_run: no run {run!r} in the log; its runs: {', '.join(runs)}")
    return run


def _evenly(rows: pd.DataFrame, count: int) -> pd.DataFrame:
    """At most ``count`` of ``rows``, evenly spaced, the first and the last among them."""
    if len(rows) <= count:
        return rows
    return rows.iloc[sorted({round(k) for k in np.linspace(0, len(rows) - 1, count)})]


def _designs_figure(best: pd.DataFrame, run: str, new_bests: pd.DataFrame, stills: Stills) -> Figure:
    """Two rows of stills: each configuration's best design, then ``run``'s new bests along its search."""
    rows = [
        (
            "Best design of each configuration (its quality: retrained fitness for two-phase strategies)",
            best,
            [
                f"{configuration_label(r.strategy, r.budget_per_design)}: {r.run_id} design {r.design_id}"
                for r in best.itertuples()
            ],
        ),
        (
            f"The new bests of {run}'s search, in order (search fitness)",
            new_bests,
            [f"design {r.design_id}, at {r.steps_total:,.0f} steps" for r in new_bests.itertuples()],
        ),
    ]
    columns = max(len(best), len(new_bests), 1)
    fig = plt.figure(figsize=(2.8 * max(columns, 3), 5.4), layout="constrained")
    fig.suptitle(
        "Designs found, each replayed with its logged controller to its last frame"
        " (Experiment 3: do smaller budgets find simpler designs?)",
        fontsize=10,
    )
    for subfigure, (title, chosen, captions) in zip(fig.subfigures(2, 1), rows):
        subfigure.suptitle(title, fontsize=9, x=0.01, ha="left")
        images = stills(chosen) if len(chosen) else []
        for k, ax in enumerate(subfigure.subplots(1, columns, squeeze=False)[0]):
            ax.set_axis_off()
            if k < len(images):
                row = chosen.iloc[k]
                ax.imshow(images[k])
                ax.set_title(f"{captions[k]}\nfitness {row['fitness']:.4g}, complexity {row['complexity']}", fontsize=7)
    return fig


NO_TIMESTAMPS = "no started_at / finished_at in this log (written before coopt logged them): no timeline"
LABELLED_WORKERS = 48  # above this many, the y axis names the nodes instead of every worker


def _workers_figure(frame: pd.DataFrame, busy: statistics.WorkerBusy) -> Figure:
    """One bar per task per worker (x: seconds since the first task started), the
    workers grouped by node; white between bars is a worker waiting for work."""
    workers = list(busy.table.index)
    fig, ax = plt.subplots(figsize=(10, min(16.0, max(2.5, 0.25 * len(workers) + 1.2))))
    ax.set_xlabel("seconds since the first task started (workers' clocks)")
    ax.set_title(
        f"Workers: one bar per task; busy fraction (busy / dispatch span) "
        f"mean {busy.table['busy_fraction'].mean() if workers else float('nan'):.2f}",
        fontsize=10,
    )
    if not workers:
        ax.text(0.5, 0.5, NO_TIMESTAMPS, ha="center", va="center", wrap=True, transform=ax.transAxes)
        ax.set_yticks([])
        return fig
    timed = frame.dropna(subset=["started_at", "finished_at", "worker"])  # the rows busy.table counts
    palette = plt.get_cmap("tab10")
    phases = sorted(timed["phase"].unique(), key=lambda phase: (phase != "search", phase))
    shade = {phase: phases.index(phase) % 10 for phase in phases}
    timed = timed.sort_values("started_at")
    # each worker's bars in the order it ran them (workers in the order they first started a task),
    # drawn as one collection: one per worker cost a second at a paper's 540 workers
    worker, first_seen = pd.factorize(timed["worker"])
    order = np.argsort(worker, kind="stable")
    worker = worker[order]
    start = timed["started_at"].to_numpy()[order]
    finish = timed["finished_at"].to_numpy()[order]
    group_start = np.searchsorted(worker, worker)
    # consecutive tasks alternate in shade, so back-to-back bars stay apart without a fake gap
    alpha = 1.0 - 0.35 * ((np.arange(len(worker)) - group_start) % 2)
    colours = palette(timed["phase"].map(shade).astype(int).to_numpy()[order], alpha=alpha)
    bottom = pd.Index(workers).get_indexer(first_seen)[worker] - 0.4
    _bars(ax, start - busy.start, finish - start, bottom, 0.8, colours)
    nodes = busy.table["node_id"].to_numpy()
    edges = [i for i in range(1, len(workers)) if nodes[i] != nodes[i - 1]]
    for edge in edges:
        ax.axhline(edge - 0.5, color="black", linewidth=0.6)
    if len(workers) <= LABELLED_WORKERS:
        ax.set_yticks(range(len(workers)), [f"{w} ({str(n)[:8]})" for w, n in zip(workers, nodes)], fontsize=7)
    else:
        bounds = [0, *edges, len(workers)]
        ax.set_yticks(
            [(a + b - 1) / 2 for a, b in zip(bounds, bounds[1:])],
            [f"node {str(nodes[a])[:8]}" for a in bounds[:-1]],
            fontsize=7,
        )
    ax.set_ylim(len(workers) - 0.5, -0.5)
    ax.set_xlim(0.0, busy.span)
    handles = [Patch(color=palette(i % 10), label=phase) for i, phase in enumerate(phases)]
    ax.legend(
        handles=handles, title="phase", fontsize=8, title_fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0)
    )
    return fig


def _bars(
    ax: Axes, start: np.ndarray, width: np.ndarray, bottom: np.ndarray, height: float, colours: np.ndarray
) -> None:
    """``ax.broken_barh(zip(start, width), (bottom, height), facecolors=colours, linewidth=0)`` for each
    bar's ``bottom``, all the rectangles built in one array into one collection, and without updating the
    data limits (the timeline sets its limits itself): at a paper's 155,000 tasks, broken_barh took seconds."""
    bottom = np.broadcast_to(np.asarray(bottom, dtype=float), start.shape)
    top = bottom + height
    x0, x1 = start, start + width
    vertices = np.stack(
        [np.stack([x0, bottom], -1), np.stack([x0, top], -1), np.stack([x1, top], -1), np.stack([x1, bottom], -1)],
        axis=1,
    )
    ax.add_collection(PolyCollection(vertices, facecolors=colours, linewidth=0), autolim=False)


def _save(fig: Figure, stem: Path, formats: Sequence[str]) -> list[Path]:
    """Write one figure in every format and release it."""
    paths = [stem.with_suffix(f".{fmt}") for fmt in formats]
    for path in paths:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return paths


# ---------------------------------------------------------------- summary


def _number(value: float) -> str:
    """Compact number for tables; a dash for missing values."""
    return "-" if pd.isna(value) else f"{value:.4g}"


def _count(value: float) -> str:
    """Steps and design counts, with thousands separators."""
    return "-" if pd.isna(value) else f"{value:,.0f}"


def format_interval(mean: float, low: float, high: float) -> str:
    """``mean [low, high]`` for a table cell."""
    return "-" if pd.isna(mean) else f"{_number(mean)} [{_number(low)}, {_number(high)}]"


def _markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A GitHub-flavoured Markdown table, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _final_table(table: pd.DataFrame) -> list[str]:
    """Per-configuration final quality and accounting; # numbers the configurations."""
    header = [
        "#",
        "configuration",
        "runs",
        "final quality [band]",
        "at steps",
        "designs / run",
        "search steps / run",
        "retrain steps / run",
    ]
    rows = [
        [
            str(number),
            label,
            f"{row['runs_with_final']}/{row['runs']}",
            format_interval(row["final_mean"], row["final_low"], row["final_high"]),
            _count(row["final_steps"]),
            _count(row["designs_per_run"]),
            _count(row["search_steps_per_run"]),
            _count(row["retrain_steps_per_run"]),
        ]
        for number, (label, row) in enumerate(table.iterrows(), start=1)
    ]
    return _markdown_table(header, rows)


def _improvement_table(table: pd.DataFrame) -> list[str]:
    """P(row > column) on final values with its band; columns by configuration number."""
    labels = list(table.index)
    rows = []
    for number, (label, row) in enumerate(table.iterrows(), start=1):
        cells = []
        for other in labels:
            name = statistics.improvement_column(other)
            cells.append(format_interval(row[name], row[f"{name} low"], row[f"{name} high"]))
        rows.append([f"{number}: {label}", *cells])
    return _markdown_table(["P(row > column)", *map(str, range(1, len(labels) + 1))], rows)


def _settings_notes(result: _Analysis, settings: _Settings) -> list[str]:
    """How the curves were computed: coopt's way, or the study's (services/analysis/as_study.py)."""
    if settings.as_study:
        return [
            "Drawn as the study drew them (src/plot_src.py of EtorArza/co-optimization-two-phase, "
            "see services/analysis/as_study.py): not coopt's own curves, which are in the folder above.",
            "",
            f"- x: {POINTS} points over [0, total steps]; a seed's value is its last row strictly before x; "
            "Experiment 1 and complexity against search steps (the study's `step`), the reconstructed retrain end "
            "at search steps + the run's first retrain (`step_reeval_end`), with f_best (the best of all retrains so far); "
            f"points kept where at least {study.COVERAGE:g} of the seeds have a value.",
            f"- Experiment 2 and P(best identified): budgets {', '.join(map(str, study.EXPERIMENT_2_LEFT_OUT))} left out; "
            "the study's seed loop (first seed left out, one seed past the last counted as 0) and missing values as 0.",
            f"- Bands: {study.CONFIDENCE:.0%} (5% and 95% quantiles), {settings.resamples} bootstrap resamples of the "
            f"seeds with a value, seed {settings.seed}.",
            f"- Short-run filter: runs ending below {study.SHORT_RUN_FRACTION:g} x the mean final steps_total of their "
            "configuration dropped: "
            f"{len(result.dropped_runs)} ({', '.join(result.dropped_runs) or 'none'}).",
            "- Real retrain_end runs are not drawn (the study had none); single phase curves come from single_phase runs.",
        ]
    dropped = (
        "off"
        if settings.short_run_fraction is None
        else f"runs ending below {settings.short_run_fraction:g} x mean final steps dropped: "
        f"{len(result.dropped_runs)} ({', '.join(result.dropped_runs) or 'none'})"
    )
    return [
        f"- x: {POINTS} points over [0, total steps], steps including retraining; "
        f"a point is kept where at least {settings.coverage:g} of a configuration's seeds have a value.",
        f"- Bands: {settings.confidence:.0%} percentile bootstrap of the mean over seeds, "
        f"{settings.resamples} resamples, seed {settings.seed} (the study's code used 90%).",
        f"- Short-run filter: {dropped}.",
        f"- Reconstructed retrain_end from retrain_every_new_best runs: "
        f"{'yes (each ends where its source run stopped searching, plus one retrain)' if settings.reconstruct_retrain_end else 'no'}.",
    ]


def _figure_notes(result: _Analysis, formats: Sequence[str], as_study: bool, designs_run: str | None) -> list[str]:
    """What each figure shows in this experiment, including absent comparisons."""
    ext = "/".join(formats)
    difference = ", ".join(b.label for b in result.differences) if result.differences else f"not drawn: {NO_DIFFERENCE}"
    p_best = ", ".join(b.label for b in result.p_best) if result.p_best else f"not drawn: {NO_P_BEST}"
    notes = [
        f"- `{FIGURES_FOLDER}/{BEST_SO_FAR}.{ext}`: best-so-far quality vs steps including retraining "
        "(single phase: best search fitness; two-phase: best retrained fitness).",
        f"- `{FIGURES_FOLDER}/{EVERY_NEW_BEST_MINUS_END}.{ext}`: {difference.replace(chr(10), ' ')}.",
        f"- `{FIGURES_FOLDER}/{P_BEST_IDENTIFIED}.{ext}`: {p_best}.",
        f"- `{FIGURES_FOLDER}/{COMPLEXITY}.{ext}`: complexity of the best design found by search so far.",
    ]
    if not as_study:
        notes.append(f"- `{FIGURES_FOLDER}/{WORKERS}.{ext}`: the workers' timeline, one bar per task (see Workers).")
    if designs_run is not None:
        notes.append(
            f"- `{FIGURES_FOLDER}/{DESIGNS}.{ext}`: a still of each configuration's best design, and of the new bests"
            f" of {designs_run}'s search, each replayed with its logged controller to its last frame."
        )
    return notes


def _workers_table(busy: statistics.WorkerBusy) -> list[str]:
    """Each worker's busy fraction (per node when there are many workers)."""
    if busy.table.empty:
        return [f"Not measured: {NO_TIMESTAMPS}."]
    table = busy.table
    lines = [
        f"Busy fraction = a worker's tasks' time (`started_at` to `finished_at`) over the dispatch span "
        f"(first task started to last task finished, {busy.span:,.1f} s); mean over {len(table)} workers "
        f"{table['busy_fraction'].mean():.3f}, lowest {table['busy_fraction'].min():.3f}.",
        "",
    ]
    if len(table) <= LABELLED_WORKERS:
        rows = [
            [
                worker,
                str(row["node_id"])[:12],
                str(int(row["tasks"])),
                f"{row['busy_s']:,.1f}",
                f"{row['busy_fraction']:.3f}",
            ]
            for worker, row in table.iterrows()
        ]
        return lines + _markdown_table(["worker", "node", "tasks", "busy s", "busy fraction"], rows)
    nodes = table.groupby("node_id", sort=False).agg(
        workers=("tasks", "size"), tasks=("tasks", "sum"), mean=("busy_fraction", "mean"), low=("busy_fraction", "min")
    )
    rows = [
        [str(node)[:12], str(int(r["workers"])), str(int(r["tasks"])), f"{r['mean']:.3f}", f"{r['low']:.3f}"]
        for node, r in nodes.iterrows()
    ]
    return lines + _markdown_table(["node", "workers", "tasks", "mean busy fraction", "lowest"], rows)


def _summary_markdown(
    experiment_dir: Path,
    frame: pd.DataFrame,
    result: _Analysis,
    settings: _Settings,
    formats: Sequence[str],
    busy: statistics.WorkerBusy | None,
    designs_run: str | None,
) -> str:
    """The human-readable summary: settings, tables, figure notes."""
    problems = ", ".join(sorted(map(str, frame["problem"].unique())))
    # logs written before retrain_seed existed retrained with a fresh seed
    retrain_seeds = ", ".join(sorted(map(str, frame["retrain_seed"].unique()))) if "retrain_seed" in frame else "fresh"
    lines = [
        f"# Report: {experiment_dir.name}{' (as the study drew it)' if settings.as_study else ''}",
        "",
        f"Source: `{LOG_NAME}`, {frame['run_id'].nunique()} runs, {len(frame)} rows; "
        f"problem: {problems}; total steps per run: {_count(frame['total_steps'].max())}; "
        f"retrain seed: {retrain_seeds}.",
        "",
        *_settings_notes(result, settings),
        "",
        "## Final quality",
        "",
        *_final_table(result.table),
        "",
        "Quality is the best search fitness (single_phase) or the best retrained fitness (two-phase), "
        'at x = total steps, or where a reconstruction ends ("at steps"). '
        "Reconstructed configurations have no rows of their own, hence no accounting.",
        "",
        "## Probability of improvement on final values",
        "",
        "P(a run of the row configuration ends better than one of the column), ties count 1/2 "
        "(Mann-Whitney U / nm), with its bootstrap band. Columns are the configuration numbers (#) above.",
        "",
        *_improvement_table(result.table),
        "",
        "## Figures",
        "",
        *_figure_notes(result, formats, settings.as_study, designs_run),
        "",
    ]
    if busy is not None:
        lines += ["## Workers", "", *_workers_table(busy), ""]
    return "\n".join(lines)


# -------------------------------------------------------------------- entry

# coopt's defaults (a 95% band; a point kept where 75% of the seeds have a value): the study's
# code used a 90% band, which --as-study takes, and the same coverage.
DEFAULT_CONFIDENCE = 0.95
DEFAULT_COVERAGE = 0.75


def _check_as_study_options(
    confidence: float, coverage: float, reconstruct_retrain_end: bool, short_run_fraction: float | None
) -> None:
    """--as-study fixes the study's settings; a different one asked for with it is a contradiction."""
    given = {
        "confidence": confidence != DEFAULT_CONFIDENCE,
        "coverage": coverage != DEFAULT_COVERAGE,
        "reconstruct_retrain_end": reconstruct_retrain_end,
        "short_run_fraction": short_run_fraction is not None,
    }
    clashing = [name for name, set_ in given.items() if set_]
    if clashing:
        raise ReportError(
            f"{clashing[0]}: not with --as-study, which uses the study's settings "
            f"({study.CONFIDENCE:.0%} band, coverage {study.COVERAGE:g}, reconstructed retrain end, "
            f"short-run filter {study.SHORT_RUN_FRACTION:g})"
        )


def write_report(
    experiment_dir: str | Path,
    *,
    confidence: float = DEFAULT_CONFIDENCE,
    resamples: int = 2000,
    coverage: float = DEFAULT_COVERAGE,
    formats: Sequence[str] | str = ("png",),
    reconstruct_retrain_end: bool = False,
    seed: int = 0,
    short_run_fraction: float | None = None,
    as_study: bool = False,
    stills: Stills | None = None,
    designs_run: str | None = None,
) -> list[Path]:
    """Write the figures and summaries of one experiment; return the paths written.

    ``short_run_fraction`` (the study used 0.95) drops runs whose final
    steps fall below that fraction of the mean. ``as_study`` draws them as
    the study's code did, into ``experiment_dir/as_study/``, with the study's
    fixed settings (passing ``confidence``, ``coverage``,
    ``reconstruct_retrain_end`` or ``short_run_fraction`` with it is an
    error). ``stills`` draws ``designs`` too (see the module docstring), with
    the new bests of ``designs_run`` (default: the run that found the best
    design of all). Raises ``ReportError`` naming the file or option when the
    log or the options are unusable; nothing is written then.
    """
    directory = Path(experiment_dir)
    names = _check_formats(formats)
    if as_study:
        _check_as_study_options(confidence, coverage, reconstruct_retrain_end, short_run_fraction)
        if stills is not None:
            raise ReportError("designs: the designs figure is coopt's, not the study's; draw it without --as-study")
        confidence = study.CONFIDENCE
    if designs_run is not None and stills is None:
        raise ReportError("designs_run: names the run of the designs figure, so it needs designs (--designs)")
    settings = _Settings(confidence, resamples, coverage, reconstruct_retrain_end, seed, short_run_fraction, as_study)
    frame = _read_log(directory)
    try:
        result = (_analyse_as_study if as_study else _analyse)(frame, settings)
    except ValueError as error:
        raise ReportError(f"{directory / LOG_NAME}: {error}") from error
    out = directory / AS_STUDY_DIR if as_study else directory
    figures_dir = out / FIGURES_FOLDER
    figures_dir.mkdir(parents=True, exist_ok=True)
    written = []
    figures = _figures(result, confidence, as_study)
    busy = None
    if not as_study:  # the timeline is about this experiment's workers, not the study's curves
        busy = statistics.worker_busy(frame)
        figures[WORKERS] = _workers_figure(frame, busy)
    if stills is not None:
        best = statistics.best_designs(frame)
        if best.empty:
            raise ReportError(f"{directory / LOG_NAME}: no quality rows yet, so no designs to show")
        designs_run = _designs_run(frame, best, designs_run)
        new_bests = _evenly(statistics.search_new_bests(frame, designs_run), NEW_BESTS_SHOWN)
        figures[DESIGNS] = _designs_figure(best, designs_run, new_bests, stills)
    for stem, fig in figures.items():
        written += _save(fig, figures_dir / stem, names)
    markdown = out / SUMMARY_NAME
    markdown.write_text(_summary_markdown(directory, frame, result, settings, names, busy, designs_run))
    table = out / SUMMARY_TABLE_NAME
    result.table.to_csv(table)
    return [*written, markdown, table]
