"""examples/quick-evogym.yaml end to end through Ray, on 2 workers.

The example itself takes about 5 minutes, so the test runs a spec derived from
it: the same problem, strategies, learner and search, with one seed, a
smaller total budget, 4 PPO updates of 32 steps per design and a population
of 3 (so the GA breeds a second generation in the single-phase quarter-budget
run). Most of each design's steps are its 500-step evaluation episode.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from coopt.envs.registry import make_problem
from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import parse_spec_text, validate
from coopt.services.storage.store import ExperimentStore
from coopt.workers.learners.ppo import replay

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "quick-evogym.yaml"
TOTAL = 2300  # the quarter-budget single-phase run fits 4 designs of (1 + 1) x 32 + 500 steps


def test_quick_evogym_example_runs_through_ray(ray_session, tmp_path):
    spec = parse_spec_text(EXAMPLE.read_text())
    validate(spec)  # the example itself is a valid spec
    spec.update(
        total_steps=TOTAL, seeds=1, problem_params={"quantity": 4, "length": 32}, search_params={"population": 3}
    )
    experiment = validate(spec)
    assert (experiment.learner, experiment.search) == ("ppo", "evogym_ga")

    folder = run_experiment(experiment, tmp_path, workers=2, progress=False)

    rows = pd.read_parquet(folder / "evaluations.parquet")
    assert set(rows["run_id"]) == {run.run_id for run in experiment.runs}
    assert set(rows["problem"]) == {"evogym"} and set(rows["learner"]) == {"ppo"}
    assert not rows["failed"].any() and np.isfinite(rows["fitness"]).all()
    # quantity + 1 rollouts exactly (the study's), plus one evaluation of at most 500 steps: below 50 updates
    # only the one after update 0 can be due, and without it the learner evaluates after the last
    evaluation_steps = rows["steps"] - (rows["quantity"] + 1) * rows["length"]
    assert ((evaluation_steps >= 1) & (evaluation_steps <= 500)).all()
    assert (rows["physics_steps"] == 30 * rows["steps"]).all()
    assert (rows["phase"] == "retrain").any()
    assert rows["design_id"].max() >= 3  # a second GA generation was trained

    problem = make_problem("evogym", {})
    for row in rows.itertuples():
        design = json.loads(row.design)
        problem.validate(design)
        assert row.complexity == problem.complexity(design).value
        assert json.loads(row.complexity_detail) == problem.complexity(design).detail
    searched = rows[rows["phase"] == "search"]
    assert (searched.groupby("run_id")["design"].nunique() == searched.groupby("run_id").size()).all()

    best = rows.loc[rows["fitness"].idxmax()]  # a controller trained in a worker replays here
    assert replay(problem, json.loads(best.design), json.loads(best.controller)).fitness == best.fitness

    store = ExperimentStore(folder / "state.sqlite")
    try:
        for run_id, steps in rows.groupby("run_id")["steps"].sum().items():
            balance = store.balance(run_id)
            assert balance.used_total == steps <= balance.total == TOTAL
    finally:
        store.close()
