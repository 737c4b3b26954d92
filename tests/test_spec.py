"""Specs are validated at the door: every bad input names its field."""

from __future__ import annotations

import pytest

from coopt.services.experiment.spec import SpecError, parse_spec_text, validate
from tests.service_harness import TINY

GOOD = {
    "name": "t",
    "problem": "rem2d",
    "total_steps": 100_000,
    "seeds": 2,
    "strategies": [
        {"name": "single_phase", "budget_per_design": 1.0},
        {"name": "retrain_end", "budget_per_design": 0.25},
    ],
    "problem_params": {"quantity": 8, "length": 100},
    "search_params": {"population": 6},
}


def with_(**changes):
    return {**GOOD, **changes}


def test_a_good_spec_resolves_runs_and_allowances():
    experiment = validate(GOOD)
    assert [r.run_id for r in experiment.runs] == [
        "single_phase-1-s1",
        "single_phase-1-s2",
        "retrain_end-0.25-s1",
        "retrain_end-0.25-s2",
    ]
    end = experiment.runs[2]
    # gym-rem 2D charges the study's length + 1 env steps per episode
    assert (end.search_allowance.quantity, end.search_allowance.steps) == (2, 202)
    assert (end.retrain_allowance.quantity, end.retrain_allowance.steps) == (8, 808)
    assert experiment.learner == "cmaes" and experiment.search == "tournament_ga"
    assert experiment.search_params["population"] == 6 and experiment.search_params["tournament_size"] == 4


@pytest.mark.parametrize(
    "spec, field",
    [
        (with_(problem="quake3"), "problem: unknown problem 'quake3'"),
        (with_(strategies=[{"name": "retrain_sometimes", "budget_per_design": 0.5}]), "strategies.0.name"),
        (with_(strategies=[{"name": "single_phase", "budget_per_design": 1.5}]), "strategies.0.budget_per_design"),
        (with_(strategies=[{"name": "single_phase", "budget_per_design": 0}]), "strategies.0.budget_per_design"),
        (
            with_(strategies=[{"name": "single_phase", "budget_per_design": 0.05}]),
            "strategies.0.budget_per_design: budget_per_design 0.05 leaves quantity at 0",
        ),
        (with_(total_steps=900), "total_steps: 900 is smaller than one design's budget"),
        (with_(total_steps=-5), "total_steps"),
        (with_(seeds=0), "seeds"),
        (with_(seeds=[3, 3]), "seeds"),
        (with_(colour="red"), "colour: unknown field"),
        (with_(knob="speed"), "knob"),
        (with_(problem_params={"quantity": 0}), "problem_params.quantity"),
        (with_(problem_params={"gravity": 3}), "problem_params.gravity: unknown field"),
        (
            with_(problem_params={"param_mutation_prob": 5e-324, "morph_mutation_prob": 0.0}),
            "problem: rem2d.mutate raised RuntimeError: 10,000 draws gave no child that differs from its parent",
        ),
        (with_(learner_params={"popsize": 1}), "learner_params.popsize: Input should be greater than or equal to 2"),
        (with_(search_params={"population": 1}), "search_params.population"),
        (with_(search_params={"elitism": True}), "search_params.elitism: unknown field"),
        (
            with_(search_params={"population": 10**12}),
            "search_params.population: 1000000000000 is more than 100,000 designs per generation",
        ),
        (with_(learner="sgd"), "learner: unknown learner 'sgd'"),
        (with_(strategies=[]), "strategies"),
        (with_(name="../etc"), "name"),
        (
            with_(strategies=[{"name": "single_phase", "budget_per_design": 1.0}] * 2),
            "strategies.1: single_phase @ 1 is listed twice",
        ),
    ],
)
def test_bad_specs_name_the_field(spec, field):
    with pytest.raises(SpecError) as err:
        validate(spec)
    assert str(err.value).startswith(field.split(":")[0])
    assert field in str(err.value)


def test_malformed_text_is_a_spec_error():
    with pytest.raises(SpecError, match="not valid YAML"):
        parse_spec_text("name: [unclosed")
    with pytest.raises(SpecError, match="must be a mapping"):
        parse_spec_text("- just\n- a list\n")


def test_a_stored_spec_is_compared_by_value_not_by_key_order(tmp_path):
    from coopt.services.experiment.runner import open_store

    first = {**TINY, "problem_params": {"quantity": 6, "length": 100}}
    store = open_store(validate(first), tmp_path)
    store.close()
    reordered = {**TINY, "problem_params": {"length": 100, "quantity": 6}}  # as yaml.safe_dump re-saves it
    open_store(validate(reordered), tmp_path).close()
    changed = {**TINY, "problem_params": {"length": 100, "quantity": 5}}
    with pytest.raises(SpecError, match="^name: .* with a different spec"):
        open_store(validate(changed), tmp_path)
