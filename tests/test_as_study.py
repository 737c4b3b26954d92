"""coopt report --as-study: the study's plot_src.py statistics, checked on a hand-built log
whose curves are worked out below (grid 0, 100, ..., 1000)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from coopt.services.analysis import as_study, statistics
from coopt.services.analysis.report import ReportError, write_report
from tests.test_analysis import NAN, POINTS, hand_log

BOOT = {"resamples": 200, "seed": 0}


def by_label(curves):
    return {c.label: c for c in curves}


def test_experiment_1_single_phase_is_f_best_strictly_before_each_search_step():
    single = by_label(as_study.quality_curves(hand_log(), points=POINTS))["single_phase @ 0.5"]
    # seed 1 reaches 1, 3, 5 at search steps 150, 300, 600; a row counts only strictly before x
    np.testing.assert_array_equal(single.values[0], [NAN, NAN, 1, 1, 3, 3, 3, 5, 5, 5, 5])
    np.testing.assert_array_equal(single.values[1], [NAN, NAN, NAN, 2, 2, 2, 2, 2, 4, 4, 4])
    assert single.kept.tolist() == [False] * 3 + [True] * 8


def test_experiment_1_retrain_end_is_f_best_of_all_retrains_at_step_reeval_end():
    curves = by_label(as_study.quality_curves(hand_log(), points=POINTS))
    assert set(curves) == {"single_phase @ 0.5", "retrain_end (reconstructed from retrain_every_new_best @ 0.5)"}
    rebuilt = curves["retrain_end (reconstructed from retrain_every_new_best @ 0.5)"]
    # seed 1: retrains at search steps 100, 300, 400 (+ first retrain's 200) = 300, 500, 600, f 5, 4, 7:
    # f_best stays 5 after the worse retrain (coopt's own reconstruction drops to 4), and holds to the end
    np.testing.assert_array_equal(rebuilt.values[0], [NAN, NAN, NAN, NAN, 5, 5, 5, 7, 7, 7, 7])
    np.testing.assert_array_equal(rebuilt.values[1], [NAN, NAN, NAN, NAN, 3, 6, 6, 6, 6, 6, 6])


def test_experiment_2_uses_the_studys_seed_loop_and_counts_missing_as_zero():
    (band,) = as_study.every_new_best_minus_end(hand_log(), points=POINTS, **BOOT)
    # seeds 1, 2 looped as 2, 3 (seed 1 left out, seed 3 absent counts 0). Seed 2: every new best's
    # f_best at steps_total 300, 600 (3, 6) minus retrain end's f at 300, 400 (3, 6)
    np.testing.assert_array_equal(band.x, np.arange(0, 1001, 100))
    np.testing.assert_allclose(band.mean, [0, 0, 0, 0, 0, -1.5, -1.5, 0, 0, 0, 0])
    assert np.all(band.low <= band.mean + 1e-12) and np.all(band.mean <= band.high + 1e-12)


def test_p_best_identified_against_search_steps_with_the_studys_seed_loop():
    (band,) = as_study.p_best_identified(hand_log(), points=POINTS, **BOOT)
    # seed 2's retrains at search steps 100, 200 are each the best so far; seed 3 does not exist
    np.testing.assert_allclose(band.mean, [0, 0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5])


def test_budgets_0_75_and_1_are_left_out_of_experiment_2():
    log = hand_log()
    log = log.assign(budget_per_design=np.where(log.strategy == "retrain_every_new_best", 1.0, log.budget_per_design))
    assert as_study.every_new_best_minus_end(log, points=POINTS, **BOOT) == []
    assert as_study.p_best_identified(log, points=POINTS, **BOOT) == []


def test_complexity_of_the_first_search_row_with_the_highest_fitness():
    single = by_label(as_study.complexity_curves(hand_log(), points=POINTS))["single_phase @ 0.5"]
    np.testing.assert_array_equal(single.values[0], [NAN, NAN, 2, 2, 3, 3, 3, 5, 5, 5, 5])


def test_band_resamples_only_the_seeds_with_a_value():
    curve = by_label(as_study.quality_curves(hand_log(), points=POINTS))["single_phase @ 0.5"]
    full = as_study.band(curve, **BOOT)
    np.testing.assert_array_equal(full.x, np.arange(300, 1001, 100))
    np.testing.assert_allclose(full.mean, [1.5, 2.5, 2.5, 2.5, 3.5, 4.5, 4.5, 4.5])
    # 90% band of the mean of two values: between them
    assert np.all(full.low >= 1) and np.all(full.high <= 5)


def write_log(folder, frame: pd.DataFrame):
    folder.mkdir()
    frame.to_parquet(folder / "evaluations.parquet")
    return folder


def test_report_as_study_writes_its_own_folder_and_says_how_it_was_drawn(tmp_path):
    folder = write_log(tmp_path / "exp", hand_log())
    paths = write_report(folder, as_study=True, resamples=200)
    assert all(as_study_dir in p.parents for p in paths for as_study_dir in [folder / "as_study"])
    for figure in ("best_so_far", "every_new_best_minus_end", "p_best_identified", "complexity"):
        assert (folder / "as_study" / "figures" / f"{figure}.png").stat().st_size > 0
    summary = (folder / "as_study" / "summary.md").read_text()
    assert "as the study drew it" in summary and "90%" in summary and "retrain seed: search" in summary
    assert not (folder / "figures").exists()


@pytest.mark.parametrize(
    "options, field",
    [({"confidence": 0.99}, "confidence"), ({"reconstruct_retrain_end": True}, "reconstruct_retrain_end")],
)
def test_as_study_refuses_settings_it_fixes(tmp_path, options, field):
    folder = write_log(tmp_path / "exp", hand_log())
    with pytest.raises(ReportError, match=f"^{field}: not with --as-study"):
        write_report(folder, as_study=True, **options)
    assert sorted(p.name for p in folder.iterdir()) == ["evaluations.parquet"]


def test_as_study_needs_retrain_every_new_best_runs_and_writes_nothing_without(tmp_path):
    folder = write_log(tmp_path / "exp", hand_log().query("strategy != 'retrain_every_new_best'"))
    with pytest.raises(ReportError, match="--as-study: the log has no retrain rows of retrain_every_new_best"):
        write_report(folder, as_study=True)
    assert sorted(p.name for p in folder.iterdir()) == ["evaluations.parquet"]


def test_short_runs_are_judged_against_their_own_configuration():
    log = hand_log()
    # retrain_end's run ends at 700, below 0.95 x the mean of all runs (750), but it is the
    # only run of its configuration: kept, where a global mean would drop it
    assert "retrain_end-0.5-1" not in set(statistics.drop_short_runs(log, 0.95)["run_id"])
    assert "retrain_end-0.5-1" in set(as_study.prepare(log)["run_id"])
    # every-new-best seed 2 ends at 700 against its configuration's mean of 850: dropped
    assert "retrain_every_new_best-0.5-2" not in set(as_study.prepare(log)["run_id"])
