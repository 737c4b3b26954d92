"""The served OpenAPI document says what this server takes, and the server takes what it says: the
plug-in names it knows (``package.module:Class`` only with ``--allow-module-plugins``), each strategy's
own rules, the budget knobs, JSON Schema's integers, an example, and links from a submission to its experiment.
In-process: the app is built, not served (tests/test_module_plugins.py serves it)."""

from __future__ import annotations

import json
import sys

import jsonschema
import numpy as np
import pytest

from coopt.envs.registry import PROBLEMS, make_problem
from coopt.envs.rem2d.problem import Rem2DParams
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, CLASS_PATTERN, PluginPolicy, SpecError, validate
from coopt.services.server.admission import admit
from coopt.services.server.app import create_app
from coopt.services.server.coordinator import Coordinator
from coopt.services.server.errors import ServiceError
from coopt.services.server.schemas import Limits
from coopt.strategies.search import SEARCHES, make_search
from coopt.strategies.search.mcts import MCTSParams
from coopt.workers.learners import LEARNERS, make_learner
from coopt.workers.learners.ppo import PPOParams
from tests.test_plugins import installed  # noqa: F401 - a fixture
from tests.test_spec import with_

FIELDS = ("problem", "learner", "search")
BUILT_IN = {"problem": "rem2d", "learner": "cmaes", "search": "tournament_ga"}
GESP = {"name": "single_phase", "budget_per_design": 0.5, "early_stop": "gesp"}


def document(tmp_path, allow_module_plugins: bool = False) -> dict:
    return create_app(Coordinator(tmp_path / "data"), allow_module_plugins=allow_module_plugins).openapi()


def spec_validator(served: dict) -> jsonschema.Validator:
    """The served ExperimentSpec schema, its references resolved within the document."""
    schema = {**served["components"]["schemas"]["ExperimentSpec"], "components": served["components"]}
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("allow", [False, True], ids=["default", ALLOW_MODULE_PLUGINS])
def test_the_schema_offers_the_known_names_and_module_class_only_with_the_flag(tmp_path, allow):
    served = document(tmp_path, allow)
    schema = spec_validator(served)
    for field in FIELDS:
        assert schema.is_valid(with_(**{field: BUILT_IN[field]}))
        assert schema.is_valid(with_(**{field: "tests.plugin_cases:SmallGA"})) is allow
        assert not schema.is_valid(with_(**{field: "A"}))  # neither known nor module:Class
    assert (CLASS_PATTERN in json.dumps(served)) is allow


def test_a_name_an_installed_package_registers_is_offered_if_a_spec_can_name_it(tmp_path, installed):  # noqa: F811
    installed(
        "my_plugins", "[coopt.problems]\nmy_rem2d = coopt.envs.rem2d.problem:Rem2DProblem\n9lives = envs:Nothing\n"
    )
    problem = document(tmp_path)["components"]["schemas"]["ExperimentSpec"]["properties"]["problem"]
    assert problem["enum"] == ["evogym", "my_rem2d", "rem2d", "rem3d", "robogrammar"]  # not 9lives: no spec can


@pytest.fixture
def traced(tmp_path, monkeypatch):
    """``traced_plugin:Traced`` (rem2d under a module:Class name), and the file its import creates."""
    trace = tmp_path / "imported"
    (tmp_path / "traced_plugin.py").write_text(
        f"from pathlib import Path\nfrom coopt.envs.rem2d.problem import Rem2DProblem\nPath({str(trace)!r}).touch()\n"
        "class Traced(Rem2DProblem):\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield trace
    sys.modules.pop("traced_plugin", None)


def submit(spec: dict, allow_module_plugins: bool):
    return admit(json.dumps(spec).encode(), "application/json", Limits(), PluginPolicy.installed(allow_module_plugins))


@pytest.mark.parametrize("field", FIELDS)
def test_without_the_flag_a_module_class_name_is_refused_before_it_is_imported(traced, field):
    with pytest.raises(ServiceError) as err:
        submit(with_(**{field: "traced_plugin:Traced"}), allow_module_plugins=False)
    assert err.value.status_code == 422
    assert err.value.detail.startswith(f"{field}: traced_plugin:Traced names a module to import")
    assert ALLOW_MODULE_PLUGINS in err.value.detail
    assert "traced_plugin" not in sys.modules and not traced.exists()


def test_with_the_flag_a_module_class_name_is_imported_and_checked(traced):
    experiment = submit(with_(problem="traced_plugin:Traced"), allow_module_plugins=True)
    assert experiment.spec.problem == "traced_plugin:Traced" and traced.exists()


@pytest.mark.parametrize(
    "allow, ways", [(False, "(or install a package"), (True, "(or name a class as package.module:Class, or install")]
)
def test_an_unknown_name_is_refused_with_the_names_the_server_knows(allow, ways):
    with pytest.raises(ServiceError) as err:
        submit(with_(search="annealing"), allow_module_plugins=allow)
    assert err.value.detail.startswith(
        f"search: unknown search 'annealing'; known: evogym_ga, mcts, tournament_ga {ways}"
    )


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"strategies": [{"name": "single_phase", "budget_per_design": 0.5, "eta": 3}]}, "strategies.0.eta"),
        ({"strategies": [{"name": "successive_halving", "budget_per_design": 1.0}]}, "strategies.0.budget_per_design"),
        ({"strategies": [{"name": "successive_halving", "budget_per_design": 0.5, "eta": 1}]}, "strategies.0.eta"),
        (
            {
                "strategies": [
                    {"name": "single_phase", "budget_per_design": 0.5, "early_stop_params": {"cap_ratio": 0.1}}
                ]
            },
            "strategies.0.early_stop_params: only with early_stop",
        ),
        (
            {"strategies": [{**GESP, "early_stop_params": {"grace_ratio": 1.5}}]},
            "strategies.0.early_stop_params.grace_ratio",
        ),
        (
            {"strategies": [{**GESP, "early_stop_params": {"reference_ratio": 0.5}}]},  # ctalatii's, not gesp's
            "strategies.0.early_stop_params.reference_ratio",
        ),
        ({"problem_params": {"quantity": 0, "length": 100}}, "problem_params.quantity"),
        ({"problem_params": {"quantity": 8, "length": "100"}}, "problem_params.length"),
        ({"problem_params": {"quantity": True, "length": 100}}, "problem_params.quantity"),
        ({"total_steps": 100_000.5}, "total_steps"),
        ({"total_steps": True}, "total_steps"),
        ({"seeds": [1.0, 1]}, "seeds"),
    ],
)
def test_what_the_schema_refuses_the_server_refuses_naming_the_field(tmp_path, changes, field):
    assert not spec_validator(document(tmp_path)).is_valid(with_(**changes))
    with pytest.raises(SpecError, match=f"^{field}"):
        validate(with_(**changes))


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"problem_params": {"quantity": 8, "length": 100, "engine": "ode"}}, "problem_params.engine"),
        ({"problem_params": {"quantity": 8, "length": 100, "gravity": -9.8}}, "problem_params.gravity"),
        ({"problem_params": {"quantity": 8, "length": 100, "terrain_seed": 1.5}}, "problem_params.terrain_seed"),
        ({"learner_params": {"sigma0": 2.0}}, "learner_params.sigma0"),  # the problem's default learner, cmaes
        ({"learner": "de", "learner_params": {"popsize": 3}}, "learner_params.popsize"),
        ({"learner": "de", "learner_params": {"sigma0": 0.3}}, "learner_params.sigma0"),  # cmaes' param, not de's
        ({"search_params": {"population": 6, "crossover_rate": 1.5}}, "search_params.crossover_rate"),
        ({"search_params": {"population": 6, "select_initial": "no"}}, "search_params.select_initial"),
    ],
)
def test_each_params_model_is_in_the_schema_and_the_server_refuses_what_it_refuses(tmp_path, changes, field):
    assert not spec_validator(document(tmp_path)).is_valid(with_(**changes))
    with pytest.raises(SpecError, match=f"^{field}: "):
        validate(with_(**changes))


def test_every_built_in_class_publishes_its_params_with_their_defaults_and_descriptions(tmp_path):
    served = document(tmp_path)
    schemas = served["components"]["schemas"]
    for field, name, model in (
        ("problem", "rem2d", Rem2DParams),
        ("learner", "ppo", PPOParams),
        ("search", "mcts", MCTSParams),
    ):
        published = schemas[f"{field}_params.{name}"]
        assert published["additionalProperties"] is False
        for option, info in model.model_fields.items():
            assert published["properties"][option]["default"] == info.default and info.description
    rem2d = schemas["problem_params.rem2d"]["properties"]
    assert rem2d["engine"]["enum"] == ["box2d", "pymunk"] and rem2d["quantity"]["default"] == 64
    names = {
        key.partition(".")[2]
        for key in schemas
        if key.startswith(("problem_params.", "learner_params.", "search_params."))
    }
    assert names == {*PROBLEMS.builtins, *LEARNERS.builtins, *SEARCHES.builtins}
    spec = with_(problem_params={"quantity": 8, "length": 100, "engine": "pymunk"}, learner_params={"popsize": 4})
    assert spec_validator(served).is_valid(spec)
    validate(spec)


@pytest.mark.parametrize(
    "strategy",
    [
        {"name": "successive_halving", "budget_per_design": 0.25, "eta": 2},
        {"name": "single_phase", "budget_per_design": 1.0, "eta": None},
        {**GESP, "early_stop_params": {"grace_ratio": 0.01, "cap_ratio": 1}},
        {**GESP, "early_stop": "ctalatii_gesp", "early_stop_params": {"reference_ratio": 0.25}},
        {**GESP, "early_stop": "median", "early_stop_params": None},
        {"name": "single_phase", "budget_per_design": 1.0, "early_stop": None, "early_stop_params": None},
    ],
)
def test_what_the_schema_accepts_of_a_strategy_the_server_accepts(tmp_path, strategy):
    assert spec_validator(document(tmp_path)).is_valid(with_(strategies=[strategy]))
    validate(with_(strategies=[strategy]))


def test_a_whole_number_written_as_a_float_is_the_integer_json_schema_says_it_is(tmp_path):
    spec = with_(total_steps=100_000.0, seeds=[1.0, 2.0], problem_params={"quantity": 8.0, "length": 100})
    schema = spec_validator(document(tmp_path))
    assert schema.is_valid(spec)
    experiment = validate(spec)
    assert experiment.spec.model_dump(include={"total_steps", "seeds"}) == {"total_steps": 100_000, "seeds": [1, 2]}
    assert type(experiment.spec.total_steps) is int and experiment.runs[0].retrain_allowance.quantity == 8
    # the params models' ints too (schemathesis' stateful phase found population 555115254180030.0 refused as no
    # integer, where the schema says it is one: it is refused for its size, as 555115254180030 is)
    params = {"search_params": {"population": 8.0}, "learner_params": {"popsize": 4.0}}
    assert schema.is_valid(with_(**params))
    problem = make_problem("rem2d", {})
    learner = make_learner("cmaes", validate(with_(**params)).learner_params)
    assert learner.params.popsize == 4 and type(learner.params.popsize) is int
    assert make_search("tournament_ga", problem, np.random.default_rng(0), {"population": 8.0}).params.population == 8
    with pytest.raises(SpecError, match=r"^search_params.population: 555115254180030 is more than 100,000"):
        validate(with_(search_params={"population": 555115254180030.0}))
    with pytest.raises(SpecError, match=r"^search_params.population: Input should be a valid integer"):
        validate(with_(search_params={"population": 8.5}))


def test_a_submission_links_to_every_route_of_the_experiment_it_created(tmp_path):
    served = document(tmp_path)
    links = served["paths"]["/experiments"]["post"]["responses"]["201"]["links"]
    routes = {
        (path, method): operation["operationId"]
        for path, methods in served["paths"].items()
        for method, operation in methods.items()
    }
    on_an_experiment = {op for (path, _), op in routes.items() if path.startswith("/experiments/{experiment_id}")}
    assert (
        set(links)
        == on_an_experiment
        == {"experiment", "delete", "cancel", "events", "evaluations", "figure", "design", "summary"}
    )
    assert all(link["parameters"] == {"experiment_id": "$response.body#/id"} for link in links.values())


def test_the_example_the_schema_offers_is_a_spec_this_server_takes(tmp_path):
    served = document(tmp_path)
    (example,) = served["components"]["schemas"]["ExperimentSpec"]["examples"]
    assert spec_validator(served).is_valid(example)
    assert [run.run_id for run in submit(example, allow_module_plugins=False).runs] == [
        "single_phase-1-s1",
        "retrain_every_new_best-0.5-s1",
    ]
