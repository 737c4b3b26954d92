"""write_report: every file from a small synthetic log, and clear errors for bad input."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from benchmarks.report import synthetic_log, write_log
from coopt.services.analysis import statistics
from coopt.services.analysis.figures import FIGURES
from coopt.services.analysis.report import ReportError, write_report


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("experiment")
    write_log(synthetic_log(seeds=4, designs=15, total_steps=20_000), directory)
    return directory


def test_report_writes_every_file(experiment: Path):
    written = write_report(experiment, resamples=50, formats=("png", "svg"), reconstruct_retrain_end=True)
    expected = [experiment / "figures" / f"{stem}.{fmt}" for stem in FIGURES for fmt in ("png", "svg")]
    expected += [experiment / "summary.md", experiment / "summary.csv"]
    assert written == expected
    assert all(path.stat().st_size > 0 for path in written)
    table = pd.read_csv(experiment / "summary.csv", index_col="configuration")
    assert len(table) == 9 + 3  # the study's configurations and three reconstructions
    assert "retrain_end (reconstructed from retrain_every_new_best @ 0.25)" in table.index
    summary = (experiment / "summary.md").read_text()
    assert "| 1 | single_phase @ 1 |" in summary and "P(row > column)" in summary
    assert "## Workers" in summary and "mean over 36 workers" in summary  # one per run: 9 configurations x 4 seeds


def test_report_without_timestamps_still_writes_the_timeline_saying_why(tmp_path: Path):
    frame = synthetic_log(seeds=2, designs=5, total_steps=5_000)
    write_log(frame.assign(started_at=float("nan"), finished_at=float("nan")), tmp_path)
    written = write_report(tmp_path, resamples=20)
    assert (tmp_path / "figures" / "workers.png") in written
    assert "Not measured: no started_at / finished_at in this log" in (tmp_path / "summary.md").read_text()


def test_report_explains_a_missing_comparison(tmp_path: Path):
    frame = synthetic_log(seeds=3, designs=10, total_steps=10_000)
    write_log(frame[frame["strategy"] == "single_phase"], tmp_path)
    written = write_report(tmp_path, resamples=20)
    assert (tmp_path / "figures" / "every_new_best_minus_end.png") in written
    summary = (tmp_path / "summary.md").read_text()
    assert "not drawn: no retrain_every_new_best configuration has a retrain_end partner" in summary
    assert "not drawn: no retrain_every_new_best runs" in summary


def test_missing_log_names_the_file(tmp_path: Path):
    with pytest.raises(ReportError, match=str(tmp_path / statistics.LOG_NAME)):
        write_report(tmp_path)


def test_empty_log_names_the_file(tmp_path: Path):
    write_log(synthetic_log(seeds=1, designs=3, total_steps=1_000).iloc[:0], tmp_path)
    with pytest.raises(ReportError, match="has no rows"):
        write_report(tmp_path)


def test_unreadable_log_names_the_file(tmp_path: Path):
    (tmp_path / statistics.LOG_NAME).write_text("not parquet")
    with pytest.raises(ReportError, match="not a readable Parquet file"):
        write_report(tmp_path)


def test_bad_options_are_report_errors(experiment: Path):
    with pytest.raises(ReportError, match="unsupported figure format"):
        write_report(experiment, formats=("bmpx",))
    with pytest.raises(ReportError, match="coverage"):
        write_report(experiment, coverage=1.5, resamples=10)
    with pytest.raises(ReportError, match="confidence"):
        write_report(experiment, confidence=0.0, resamples=10)


def test_the_timelines_bars_draw_as_broken_barh_drew_them():
    # the workers' timeline builds its rectangles itself, every worker's in one collection (broken_barh
    # bar by bar and worker by worker took seconds at a paper's scale): the same rectangles, colours and
    # pixels as ax.broken_barh once per worker
    import numpy as np
    from matplotlib import pyplot as plt

    from coopt.services.analysis.report import _bars

    rng = np.random.default_rng(0)
    start, width = np.cumsum(rng.uniform(0.0, 2.0, 50)), rng.uniform(0.1, 1.5, 50)
    colours = plt.get_cmap("tab10")(rng.integers(0, 3, 50), alpha=1.0 - 0.35 * (np.arange(50) % 2))
    bottom = np.repeat([0.6, 1.6, 2.6], [20, 10, 20])  # three workers' rows
    pixels = []
    for draw in ("broken_barh", "_bars"):
        fig, ax = plt.subplots(figsize=(4, 2))
        if draw == "broken_barh":
            for row in np.unique(bottom):
                mine = bottom == row
                ax.broken_barh(list(zip(start[mine], width[mine])), (row, 0.8), facecolors=colours[mine], linewidth=0)
        else:
            _bars(ax, start, width, bottom, 0.8, colours)
        ax.set_xlim(0.0, start[-1] + 2)
        ax.set_ylim(4.0, 0.0)
        paths = [path.vertices.tolist() for collection in ax.collections for path in collection.get_paths()]
        faces = [colour for collection in ax.collections for colour in collection.get_facecolors().tolist()]
        fig.canvas.draw()
        pixels.append((paths, faces, np.asarray(fig.canvas.buffer_rgba()).tobytes()))
        plt.close(fig)
    assert pixels[0] == pixels[1]
