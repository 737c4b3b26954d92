"""examples/quick-rem3d.yaml end to end through Ray, on 2 workers.

The example itself takes a few minutes, so the test runs a spec derived from
it: the same problem, strategies, learner and search, with a smaller budget,
one seed, 4 episodes of 240 steps per design and a population of 4.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from coopt.envs.registry import make_problem
from coopt.services.experiment.runner import run_experiment
from coopt.services.experiment.spec import parse_spec_text, validate
from coopt.services.storage.store import ExperimentStore

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "quick-rem3d.yaml"


def test_quick_rem3d_example_runs_through_ray(tmp_path):
    spec = parse_spec_text(EXAMPLE.read_text())
    validate(spec)  # the example itself is a valid spec
    spec.update(
        total_steps=6000,
        seeds=1,
        problem_params={"quantity": 4, "length": 240},
        search_params={"population": 4, "select_initial": False},
    )
    experiment = validate(spec)
    assert (experiment.learner, experiment.search) == ("de", "tournament_ga")  # the study's TwoPointsDE
    assert experiment.search_params == {
        "population": 4,
        "tournament_size": 2,
        "crossover_rate": 0.05,
        "select_initial": False,
    }

    folder = run_experiment(experiment, tmp_path, workers=2, progress=False)

    rows = pd.read_parquet(folder / "evaluations.parquet")
    assert set(rows["run_id"]) == {run.run_id for run in experiment.runs}
    assert set(rows["problem"]) == {"rem3d"} and set(rows["learner"]) == {"de"}
    assert (rows["steps"] <= rows["quantity"] * rows["length"]).all()
    assert (rows["steps"] == rows["physics_steps"]).all()
    problem = make_problem("rem3d", {})
    for row in rows.itertuples():
        design = json.loads(row.design)
        problem.validate(design)
        assert row.complexity == problem.complexity(design).value
        if row.complexity == 0:  # no servo in the genome: not simulated
            assert row.steps == 0 and row.fitness == 0.0
        elif not row.failed:
            # progress since the first step (the study's) may be a hair below 0, never near the -1 penalty
            assert row.steps == row.quantity * row.length and row.fitness > -0.01
    assert (rows["phase"] == "retrain").any() and (rows["steps"] > 0).any()
    store = ExperimentStore(folder / "state.sqlite")
    try:
        for run_id, steps in rows.groupby("run_id")["steps"].sum().items():
            balance = store.balance(run_id)
            assert balance.used_total == steps <= balance.total == 6000
    finally:
        store.close()
