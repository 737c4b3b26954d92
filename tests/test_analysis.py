"""Analysis from the evaluation log: hand-made logs with answers worked out by hand."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopt.services.analysis import statistics
from coopt.services.storage.evaluation_log import COLUMNS
from coopt.strategies.budget import on_quality_curve, quality_phase

TOTAL = 1000
POINTS = 11  # grid 0, 100, ..., 1000
NAN = np.nan


def run_rows(strategy: str, budget: float, seed: int, rows: list[tuple], total: int = TOTAL) -> pd.DataFrame:
    """One run's log rows from (phase, design_id, steps, fitness, complexity) in canonical order.

    Derives the cumulative and best-so-far columns the way the log defines them.
    """
    frame = pd.DataFrame(rows, columns=["phase", "design_id", "steps", "fitness", "complexity"])
    search = frame["phase"] == "search"
    frame["steps_total"] = frame["steps"].cumsum()
    frame["search_steps_total"] = frame["steps"].where(search, 0).cumsum()
    frame["best_fitness"] = frame.groupby("phase")["fitness"].cummax()
    previous = frame.groupby("phase")["best_fitness"].shift()
    frame["is_new_best"] = previous.isna() | (frame["fitness"] > previous)
    frame = frame.assign(
        experiment="exp",
        run_id=f"{strategy}-{budget:g}-{seed}",
        problem="toy",
        learner="none",
        strategy=strategy,
        budget_per_design=budget,
        knob="quantity",
        seed=seed,
        retrain_seed="search",
        total_steps=total,
        task_id=[f"t{i}" for i in range(len(frame))],
        design="{}",
        complexity_detail="{}",
        quantity=1,
        length=1,
        physics_steps=frame["steps"],
        controller="{}",
        node_id="n",
        worker="w",
        wall_s=0.0,
        cpu_s=0.0,
        started_at=np.nan,
        finished_at=np.nan,
        failed=False,
        rung=0,
        rung_budget=np.where(search, budget, 1.0),
        stopped_early=False,
    )
    return frame[COLUMNS]


S, R = "search", "retrain"


def hand_log() -> pd.DataFrame:
    """Three configurations whose curves are worked out in the tests below."""
    return pd.concat(
        [
            # single_phase @ 0.5: best 1,3,3,5 at steps 150..600 / best 2,2,4 at 250..750
            run_rows(
                "single_phase",
                0.5,
                1,
                [(S, 0, 150, 1.0, 2), (S, 1, 150, 3.0, 3), (S, 2, 150, 2.0, 4), (S, 3, 150, 5.0, 5)],
            ),
            run_rows("single_phase", 0.5, 2, [(S, 0, 250, 2.0, 1), (S, 1, 250, 1.0, 2), (S, 2, 250, 4.0, 3)]),
            # retrain_every_new_best @ 0.5, seed 1: retrains d0 (5), d2 (4, not best), d3 (7)
            run_rows(
                "retrain_every_new_best",
                0.5,
                1,
                [
                    (S, 0, 100, 2.0, 3),
                    (R, 0, 200, 5.0, 3),
                    (S, 1, 100, 1.0, 9),
                    (S, 2, 100, 3.0, 5),
                    (R, 2, 200, 4.0, 5),
                    (S, 3, 100, 4.0, 6),
                    (R, 3, 200, 7.0, 6),
                ],
            ),
            # seed 2: retrains d0 (3), d1 (6)
            run_rows(
                "retrain_every_new_best",
                0.5,
                2,
                [
                    (S, 0, 100, 1.0, 2),
                    (R, 0, 200, 3.0, 2),
                    (S, 1, 100, 2.0, 4),
                    (R, 1, 200, 6.0, 4),
                    (S, 2, 100, 0.0, 8),
                ],
            ),
            # retrain_end @ 0.5, seed 1: best by search d1, retrained once at the end (8)
            run_rows(
                "retrain_end",
                0.5,
                1,
                [(S, 0, 100, 1.0, 1), (S, 1, 100, 4.0, 2), (S, 2, 100, 2.0, 3), (R, 1, 400, 8.0, 2)],
            ),
        ],
        ignore_index=True,
    )


def by_label(curves: list[statistics.Curve]) -> dict[str, statistics.Curve]:
    return {c.label: c for c in curves}


def test_quality_curves_are_best_so_far_step_functions_of_steps_total():
    got = by_label(statistics.curves(hand_log(), points=POINTS))
    assert list(got) == ["single_phase @ 0.5", "retrain_end @ 0.5", "retrain_every_new_best @ 0.5"]
    single = got["single_phase @ 0.5"]
    np.testing.assert_array_equal(single.x, np.arange(0, 1001, 100))
    np.testing.assert_array_equal(single.seeds, [1, 2])
    np.testing.assert_array_equal(single.values[0], [NAN, NAN, 1, 3, 3, 3, 5, 5, 5, 5, 5])
    np.testing.assert_array_equal(single.values[1], [NAN, NAN, NAN, 2, 2, 2, 2, 2, 4, 4, 4])
    every = got["retrain_every_new_best @ 0.5"]  # best *retrained* fitness, known when the retrain ends
    np.testing.assert_array_equal(every.values[0], [NAN, NAN, NAN, 5, 5, 5, 5, 5, 5, 5, 7])
    np.testing.assert_array_equal(every.values[1], [NAN, NAN, NAN, 3, 3, 3, 6, 6, 6, 6, 6])
    end = got["retrain_end @ 0.5"]  # only the final retrain counts
    np.testing.assert_array_equal(end.values[0], [NAN] * 7 + [8, 8, 8, 8])


def test_successive_halving_quality_is_its_top_rung_by_the_one_rule_for_a_row_and_a_column():
    """A promotion to a lower rung (fitness 9) is no quality, the top rung's 5 is. The statistics
    apply on_quality_curve to the log's columns, the stream and the progress bar to one row at a
    time: the same rows count."""
    halving = run_rows(
        "successive_halving",
        0.25,
        1,
        [(S, 0, 100, 1.0, 1), (S, 1, 100, 2.0, 2), (R, 1, 200, 9.0, 2), (R, 1, 400, 5.0, 2)],
    )
    halving = halving.assign(rung=[0, 0, 1, 2], rung_budget=[0.25, 0.25, 0.5, 1.0], best_fitness=[1.0, 2.0, 9.0, 5.0])
    frame = pd.concat([hand_log(), halving], ignore_index=True)
    top = by_label(statistics.curves(frame, points=POINTS))["successive_halving @ 0.25"]
    np.testing.assert_array_equal(top.values[0], [NAN] * 8 + [5, 5, 5])
    each_row = [on_quality_curve(quality_phase(r.strategy), r.phase, r.rung_budget) for r in frame.itertuples()]
    columns = on_quality_curve(frame["strategy"].map(quality_phase), frame["phase"], frame["rung_budget"])
    assert columns.tolist() == each_row
    assert sum(each_row) == 7 + 5 + 1 + 1  # single phase's search rows, the two-phase retrains, the top rung


def test_an_early_stop_variant_label_takes_its_strategy_s_quality_phase():
    """benchmarks/strategies.py labels a strategy's early-stop variant ``strategy+rule``: a single-phase
    variant's quality is its search's (it has no retrains), a two-phase one's its retrains'."""
    assert quality_phase("single_phase+gesp") == quality_phase("single_phase") == "search"
    assert quality_phase("retrain_end+median") == quality_phase("retrain_end") == "retrain"
    assert quality_phase("someone_elses_strategy") == "retrain"


def test_coverage_rule_keeps_points_where_enough_seeds_have_data():
    strict = by_label(statistics.curves(hand_log(), points=POINTS, coverage=0.75))["single_phase @ 0.5"]
    loose = by_label(statistics.curves(hand_log(), points=POINTS, coverage=0.5))["single_phase @ 0.5"]
    assert strict.kept.tolist() == [False] * 3 + [True] * 8
    assert loose.kept.tolist() == [False] * 2 + [True] * 9
    band = statistics.band(loose)
    np.testing.assert_array_equal(band.x, np.arange(200, 1001, 100))
    np.testing.assert_allclose(band.mean, [1, 2.5, 2.5, 2.5, 3.5, 3.5, 4.5, 4.5, 4.5])


def test_retrain_end_reconstruction_uses_latest_best_by_search_plus_one_retrain():
    got = by_label(statistics.curves(hand_log(), points=POINTS, reconstruct_retrain_end=True))
    rebuilt = got["retrain_end (reconstructed from retrain_every_new_best @ 0.5)"]
    assert rebuilt.reconstructed and rebuilt.strategy == "retrain_end"
    # seed 1: new bests d0, d2, d3 at search steps 100, 300, 400, each + 200 retrain steps;
    # the value is that design's retrained fitness (4 for d2), not the best retrained so far.
    # The source searched 400 steps (seed 2: 300): a retrain_end run could have finished one
    # more 100-step design and its retrain by 400 + 100 + 200 (300 + 100 + 200), so from there
    # on what it would have found is unknown.
    np.testing.assert_array_equal(rebuilt.values[0], [NAN, NAN, NAN, 5, 5, 4, 7, NAN, NAN, NAN, NAN])
    np.testing.assert_array_equal(rebuilt.values[1], [NAN, NAN, NAN, 3, 6, 6, NAN, NAN, NAN, NAN, NAN])
    assert statistics.final_index(rebuilt) == 5  # the last point both seeds cover (coverage 0.75)
    assert list(got) == [
        "single_phase @ 0.5",
        "retrain_end @ 0.5",
        "retrain_end (reconstructed from retrain_every_new_best @ 0.5)",
        "retrain_every_new_best @ 0.5",
    ]


def test_difference_pairs_with_reconstruction_of_the_same_runs():
    quality = statistics.curves(hand_log(), points=POINTS, reconstruct_retrain_end=True)
    (diff,) = statistics.every_new_best_minus_end(quality, resamples=200)
    assert "reconstructed" in diff.label and "paired" in diff.label
    np.testing.assert_array_equal(diff.x, [300, 400, 500])
    np.testing.assert_allclose(diff.mean, [0, -1.5, -1])
    assert np.all(diff.low <= diff.mean + 1e-12) and np.all(diff.mean <= diff.high + 1e-12)


def test_difference_with_real_retrain_end_resamples_independently():
    (diff,) = statistics.every_new_best_minus_end(statistics.curves(hand_log(), points=POINTS), resamples=200)
    assert "independent" in diff.label
    np.testing.assert_array_equal(diff.x, [700, 800, 900, 1000])
    np.testing.assert_allclose(diff.mean, [-2.5, -2.5, -2.5, -1.5])


def test_no_partner_means_no_difference():
    only_single = hand_log().query("strategy == 'single_phase'")
    assert statistics.every_new_best_minus_end(statistics.curves(only_single, points=POINTS)) == []


def test_p_best_identified_counts_every_seed():
    (curve,) = statistics.p_best_identified(hand_log(), points=POINTS)
    # seed 1: d0 retrained best until d2's retrain (4 < 5) at 700, d3 (7) best at 1000
    np.testing.assert_array_equal(curve.values[0], [NAN, NAN, NAN, 1, 1, 1, 1, 0, 0, 0, 1])
    np.testing.assert_array_equal(curve.values[1], [NAN, NAN, NAN, 1, 1, 1, 1, 1, 1, 1, 1])
    band = statistics.band(curve, resamples=200)
    np.testing.assert_allclose(band.mean, [1, 1, 1, 1, 0.5, 0.5, 0.5, 1])


def test_complexity_follows_best_search_design():
    got = by_label(statistics.complexity_curves(hand_log(), points=POINTS))
    every = got["retrain_every_new_best @ 0.5"]
    np.testing.assert_array_equal(every.values[0], [NAN, 3, 3, 3, 3, 5, 5, 5, 6, 6, 6])
    single = got["single_phase @ 0.5"]
    np.testing.assert_array_equal(single.values[0], [NAN, NAN, 2, 3, 3, 3, 5, 5, 5, 5, 5])


def test_drop_short_runs_removes_crashed_runs():
    log = pd.concat(
        [
            run_rows("single_phase", 1.0, 1, [(S, 0, 1000, 1.0, 1)]),
            run_rows("single_phase", 1.0, 2, [(S, 0, 1000, 2.0, 1)]),
            run_rows("single_phase", 1.0, 3, [(S, 0, 100, 3.0, 1)]),  # mean final 700, 0.95 x 700 = 665
        ]
    )
    assert set(statistics.drop_short_runs(log)["seed"]) == {1, 2}
    (curve,) = statistics.curves(log, points=POINTS, short_run_fraction=0.95)
    np.testing.assert_array_equal(curve.seeds, [1, 2])


def test_a_configuration_pooling_unlike_runs_is_refused_naming_the_column():
    rows = [(S, 0, 100, 1.0, 1)]
    one, two = run_rows("single_phase", 0.5, 0, rows), run_rows("single_phase", 0.5, 1, rows)
    with pytest.raises(ValueError, match=r"single_phase @ 0.5: runs with different problem values"):
        statistics.check_configurations(pd.concat([one, two.assign(problem="other")]))
    with pytest.raises(ValueError, match=r"single_phase @ 0.5: runs with different knob values"):
        statistics.check_configurations(pd.concat([one, two.assign(knob="length")]))
    full = run_rows("single_phase", 1.0, 0, rows), run_rows("single_phase", 1.0, 1, rows).assign(knob="length")
    statistics.check_configurations(pd.concat(full))  # at the full budget the knob changes nothing


def test_bootstrap_band_covers_true_mean_at_about_nominal_rate():
    rng = np.random.default_rng(1)
    samples = rng.normal(loc=3.0, scale=2.0, size=(40, 400))  # 400 independent trials of 40 seeds
    _, low, high = statistics.bootstrap_band(samples, confidence=0.9, resamples=1000, seed=2)
    rate = np.mean((low <= 3.0) & (3.0 <= high))
    assert 0.84 <= rate <= 0.95  # nominal 0.90; the percentile bootstrap runs slightly narrow


def test_bootstrap_band_is_reproducible_and_nan_aware():
    values = np.array([[1.0, NAN, NAN], [3.0, 4.0, NAN], [5.0, 6.0, NAN]])
    first = statistics.bootstrap_band(values, resamples=300, seed=7)
    second = statistics.bootstrap_band(values, resamples=300, seed=7)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    mean, low, high = first
    np.testing.assert_allclose(mean[:2], [3.0, 5.0])
    assert low[0] >= 1.0 and low[0] <= 3.0 <= high[0] <= 5.0
    assert low[1] >= 4.0 and low[1] <= high[1] <= 6.0
    assert np.isnan(mean[2]) and np.isnan(low[2]) and np.isnan(high[2])


def test_bootstrap_band_is_the_nan_aware_percentile_of_the_resampled_means():
    # np.quantile where every resample has a mean, np.nanquantile where some drew only seeds without data:
    # the numbers np.nanquantile gives over all points, from the generator's multinomial counts
    rng = np.random.default_rng(4)
    values = rng.normal(size=(4, 30))
    values[rng.random(values.shape) < 0.4] = NAN
    _, low, high = statistics.bootstrap_band(values, resamples=200, seed=5)
    counts = np.random.default_rng(5).multinomial(4, np.full(4, 0.25), size=200).astype(float)
    present = ~np.isnan(values)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        means = (counts @ np.where(present, values, 0.0)) / (counts @ present)
        expected = np.nanquantile(means, [(1 - 0.95) / 2, (1 + 0.95) / 2], axis=0)
    gaps = np.isnan(means).any(axis=0)
    assert gaps.any() and not gaps.all()  # both kinds of point
    np.testing.assert_array_equal(low, expected[0])
    np.testing.assert_array_equal(high, expected[1])


def test_bootstrap_rejects_bad_settings():
    with pytest.raises(ValueError, match="confidence"):
        statistics.bootstrap_band(np.ones((3, 2)), confidence=1.0)
    with pytest.raises(ValueError, match="resamples"):
        statistics.bootstrap_band(np.ones((3, 2)), resamples=0)


@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        ([5.0, 6.0, 7.0], [1.0, 2.0], 1.0),
        ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 0.5),
        ([1.0, 2.0], [5.0], 0.0),
        ([2.0, 2.0], [1.0, 2.0], 0.75),
    ],
)
def test_probability_of_improvement_known_cases(x, y, expected):
    estimate, low, high = statistics.probability_of_improvement(x, y, resamples=300)
    assert estimate == pytest.approx(expected)
    assert low <= estimate <= high


def test_probability_of_improvement_is_mann_whitney_u_over_nm():
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 5, 30).astype(float), rng.integers(0, 5, 20).astype(float)
    ranks = pd.Series(np.concatenate([x, y])).rank().to_numpy()  # average ranks handle ties
    u = ranks[: len(x)].sum() - len(x) * (len(x) + 1) / 2
    estimate, _, _ = statistics.probability_of_improvement(x, y, resamples=10)
    assert estimate == pytest.approx(u / (len(x) * len(y)))


def test_probability_of_improvement_draws_y_after_x_from_one_generator_however_its_counts_were_cached():
    # the resample counts are cached per prefix of draws (a band's draw is a pair's first): the same numbers
    # as drawing x's counts, then y's, from a fresh generator, whether the prefix was cached or not
    rng = np.random.default_rng(6)
    x, y = rng.normal(size=7), rng.normal(size=5)
    draw = np.random.default_rng(9)
    counts_x = draw.multinomial(7, np.full(7, 1 / 7), size=300).astype(float)
    counts_y = draw.multinomial(5, np.full(5, 1 / 5), size=300).astype(float)
    scores = (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])
    expected = np.quantile(((counts_x @ scores) * counts_y).sum(axis=1) / 35, [(1 - 0.95) / 2, (1 + 0.95) / 2])
    statistics._resample_counts.cache_clear()
    cold = statistics.probability_of_improvement(x, y, resamples=300, seed=9)
    statistics._resample_counts.cache_clear()
    statistics.bootstrap_band(x, resamples=300, seed=9)  # caches x's draw alone
    warm = statistics.probability_of_improvement(x, y, resamples=300, seed=9)
    assert cold == warm
    np.testing.assert_array_equal(cold[1:], expected)


def test_summary_accounts_steps_designs_and_improvement():
    log = hand_log()
    quality = statistics.curves(log, points=POINTS, reconstruct_retrain_end=True)
    table = statistics.summary(log, quality, resamples=200)
    single = table.loc["single_phase @ 0.5"]
    assert single["final_mean"] == pytest.approx(4.5)
    assert single["designs_per_run"] == pytest.approx(3.5)
    assert single["search_steps_per_run"] == pytest.approx(675)
    assert single["retrain_steps_per_run"] == 0
    every = table.loc["retrain_every_new_best @ 0.5"]
    assert every["search_steps_per_run"] == pytest.approx(350)
    assert every["retrain_steps_per_run"] == pytest.approx(500)
    assert every[statistics.improvement_column("single_phase @ 0.5")] == 1.0
    rebuilt = table.loc["retrain_end (reconstructed from retrain_every_new_best @ 0.5)"]
    # read where the reconstruction ends (x = 500: seed 1's d2 retrained at 4, seed 2's d1 at 6)
    assert rebuilt["final_steps"] == 500 and single["final_steps"] == 1000
    assert rebuilt["final_mean"] == pytest.approx(5.0) and np.isnan(rebuilt["designs_per_run"])
    assert np.isnan(every[statistics.improvement_column("retrain_every_new_best @ 0.5")])


def test_configurations_mixing_knobs_are_refused():
    log = hand_log()
    log.loc[(log["seed"] == 2) & (log["strategy"] == "single_phase"), "knob"] = "length"
    with pytest.raises(ValueError, match="single_phase @ 0.5: runs with different knob"):
        statistics.curves(log)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 50), st.floats(-5, 5)), max_size=25),
    st.lists(st.floats(0, 60), min_size=1, max_size=8),
)
def test_step_matrix_matches_reading_the_log_top_to_bottom(events, grid):
    codes = np.array([e[0] for e in events], dtype=np.int64)
    xs = np.array([e[1] for e in events], dtype=np.int64)
    values = np.array([e[2] for e in events])
    got = statistics.step_matrix(codes, xs, values, 4, np.array(grid))
    for run in range(4):
        for j, limit in enumerate(grid):
            seen = [(x, i) for i, (c, x, _) in enumerate(events) if c == run and x <= limit]
            expected = values[max(seen)[1]] if seen else np.nan  # largest x, later row on ties
            np.testing.assert_equal(got[run, j], expected)


def test_worker_busy_is_each_workers_task_time_over_the_shared_dispatch_span():
    frame = pd.DataFrame(
        {
            "node_id": ["n1", "n1", "n1", "n1"],
            "worker": ["worker-10", "worker-10", "worker-2", "worker-2"],
            "started_at": [100.0, 103.0, 101.0, np.nan],  # a row stored before timestamps: left out
            "finished_at": [102.0, 105.0, 106.0, np.nan],
        }
    )
    busy = statistics.worker_busy(frame)
    assert busy.start == 100.0 and busy.span == 6.0  # first start 100, last finish 106
    assert list(busy.table.index) == ["worker-2", "worker-10"]  # by node, then worker number
    assert busy.table.loc["worker-10", "busy_fraction"] == pytest.approx(4 / 6)
    assert busy.table.loc["worker-2", "busy_fraction"] == pytest.approx(5 / 6)
    assert busy.table.loc["worker-10", "tasks"] == 2 and busy.table.loc["worker-2", "tasks"] == 1


def test_worker_busy_of_a_log_without_timestamps_is_empty():
    assert statistics.worker_busy(hand_log().drop(columns=["started_at", "finished_at"])).table.empty
    assert statistics.worker_busy(hand_log()).table.empty  # NaN everywhere
