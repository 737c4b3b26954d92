"""A tiny examples/quick-robogrammar.yaml through real Ray: MCTS designs, MPPI training, the full log."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import parse_spec_text, validate

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "quick-robogrammar.yaml"


def tiny_spec() -> dict:
    spec = parse_spec_text(EXAMPLE.read_text())
    validate(spec)  # the example itself is a valid spec
    spec.update(
        name="tiny-robogrammar",
        total_steps=64,
        seeds=[1],
        strategies=[
            {"name": "single_phase", "budget_per_design": 1.0},
            {"name": "retrain_every_new_best", "budget_per_design": 0.5},
        ],
        problem_params={"quantity": 4, "length": 4},
        learner_params={"first_samples": 8, "horizon": 4},
    )
    return spec


@pytest.fixture(scope="module")
def folder(ray_session, tmp_path_factory):
    return run_experiment(validate(tiny_spec()), tmp_path_factory.mktemp("rg"), workers=2, progress=False)


def test_every_row_is_a_valid_design_trained_within_budget(folder):
    frame = pq.read_table(folder / "evaluations.parquet").to_pandas()
    problem = RoboGrammarProblem()
    assert set(frame.run_id) == {"single_phase-1-s1", "retrain_every_new_best-0.5-s1"}
    assert (frame.problem == "robogrammar").all() and (frame.learner == "mppi").all()
    conn = sqlite3.connect(folder / "state.sqlite")
    for run_id, group in frame.groupby("run_id"):
        used = conn.execute("SELECT SUM(used) FROM ledger WHERE run_id = ?", (run_id,)).fetchone()[0]
        assert used == group.steps.sum() <= 64
    assert (frame.steps == frame.quantity * frame.length).all()
    for row in frame.itertuples():
        design = json.loads(row.design)
        problem.validate(design)
        assert row.complexity == problem.complexity(design).value
        assert json.loads(row.complexity_detail) == {"links": len(problem.robot(design).links)}


def test_logged_controllers_replay_to_their_logged_fitness(folder):
    frame = pq.read_table(folder / "evaluations.parquet").to_pandas()
    problem = RoboGrammarProblem()
    for row in frame[~frame.failed].itertuples():
        inputs = np.array(json.loads(row.controller)["inputs"])
        assert problem.replay(json.loads(row.design), inputs).fitness == pytest.approx(row.fitness, abs=1e-12)


def test_the_rows_are_those_pinned_before_the_matching_was_cached(folder):
    # recorded 2026-12-22, before MCTS cached its grammar matching: run, phase, design id, the
    # design's rule sequence (a digest of it) and its fitness
    frame = pq.read_table(folder / "evaluations.parquet").to_pandas().sort_values(["run_id", "phase", "design_id"])
    rows = [
        (row.run_id, row.phase, row.design_id, hashlib.sha256(row.design.encode()).hexdigest()[:12], row.fitness)
        for row in frame.itertuples()
    ]
    assert [row[:4] for row in rows] == [row[:4] for row in PINNED_ROWS]
    assert [row[4] for row in rows] == pytest.approx([row[4] for row in PINNED_ROWS], rel=1e-12)


PINNED_ROWS = [
    ("retrain_every_new_best-0.5-s1", "retrain", 0, "61f8a4f795ab", 4.012539739789492),
    ("retrain_every_new_best-0.5-s1", "retrain", 2, "4b640daa212f", 4.00141059331003),
    ("retrain_every_new_best-0.5-s1", "search", 0, "61f8a4f795ab", 3.9879395700337774),
    ("retrain_every_new_best-0.5-s1", "search", 1, "1130b60443ca", 3.373774504751847),
    ("retrain_every_new_best-0.5-s1", "search", 2, "4b640daa212f", 4.000964661238581),
    ("single_phase-1-s1", "search", 0, "61f8a4f795ab", 4.012539739789492),
    ("single_phase-1-s1", "search", 1, "1130b60443ca", 3.3465631329854997),
    ("single_phase-1-s1", "search", 2, "4b640daa212f", 4.00141059331003),
    ("single_phase-1-s1", "search", 3, "e920ad4965e5", 3.999810355723796),
]
