"""Plug-in problems, learners and searches: named as module:Class or registered as entry points,
resolved by one registry, and refused at submission, naming the field, when they break the contract."""

from __future__ import annotations

import textwrap

import pytest

from coopt.envs.plugins import PluginError
from coopt.envs.registry import PROBLEMS
from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment.spec import SpecError, validate
from coopt.strategies.search import SEARCHES
from coopt.workers.actor import Trainer
from coopt.workers.learners import LEARNERS, make_learner
from coopt.workers.learners.cmaes import CMAES
from tests.plugin_cases import SmallGA

GOOD = {
    "name": "plug",
    "problem": "rem2d",
    "total_steps": 100_000,
    "seeds": 1,
    "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
    "problem_params": {"quantity": 8, "length": 100, "engine": "pymunk"},
    "search_params": {"population": 6},
}


def with_(**changes):
    return {**GOOD, **changes}


def test_a_module_class_problem_is_the_same_problem_as_its_name():
    named, by_path = validate(GOOD), validate(with_(problem="coopt.envs.rem2d.problem:Rem2DProblem"))
    assert by_path.learner == named.learner == "cmaes" and by_path.search == named.search == "tournament_ga"
    assert by_path.search_params == named.search_params and by_path.runs == named.runs
    # the worker resolves the spec's name itself, the same way
    assert isinstance(Trainer("w").problem("coopt.envs.rem2d.problem:Rem2DProblem", {"engine": "pymunk"}), Rem2DProblem)


def test_module_class_learner_and_search():
    experiment = validate(with_(learner="coopt.workers.learners.cmaes:CMAES", search="tests.plugin_cases:SmallGA"))
    assert experiment.learner == "coopt.workers.learners.cmaes:CMAES"
    assert experiment.search_params == {"population": 6}  # a search that is not the problem's default gets no defaults
    assert isinstance(make_learner(experiment.learner, {}), CMAES)


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """An installed distribution as importlib.metadata finds one: a dist-info folder on sys.path."""

    def install(name: str, entry_points: str) -> None:
        info = tmp_path / f"{name}-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text(textwrap.dedent(entry_points))

    monkeypatch.syspath_prepend(str(tmp_path))
    return install


def test_entry_points_register_names_for_all_three_kinds(installed):
    installed(
        "my_plugins",
        """
        [coopt.problems]
        my_rem2d = coopt.envs.rem2d.problem:Rem2DProblem
        [coopt.learners]
        my_cmaes = coopt.workers.learners.cmaes:CMAES
        [coopt.searches]
        my_ga = tests.plugin_cases:SmallGA
        """,
    )
    assert "my_rem2d" in PROBLEMS.names() and "my_cmaes" in LEARNERS.names() and "my_ga" in SEARCHES.names()
    experiment = validate(with_(problem="my_rem2d", learner="my_cmaes", search="my_ga"))
    assert [r.run_id for r in experiment.runs] == ["single_phase-1-s1"]
    assert SEARCHES.load("my_ga") is SmallGA
    assert isinstance(Trainer("w").problem("my_rem2d", {"engine": "pymunk"}), Rem2DProblem)


def test_built_in_names_win_and_a_name_two_packages_claim_is_refused(installed):
    installed(
        "shadow", "[coopt.problems]\nrem2d = tests.plugin_cases:NoDefaults\nwalker = tests.plugin_cases:TextLength\n"
    )
    installed("other", "[coopt.problems]\nwalker = tests.plugin_cases:NumpyDesign\n")
    assert PROBLEMS.load("rem2d") is Rem2DProblem
    with pytest.raises(PluginError, match="'walker' is registered in 'coopt.problems' by several packages"):
        PROBLEMS.load("walker")


CASES = "tests.plugin_cases"


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"problem": f"{CASES}:NumpyDesign"},
            f"problem: {CASES}:NumpyDesign.sample_design returned a design that is not JSON (Object of type float32",
        ),
        (
            {"problem": f"{CASES}:Float64Design"},
            f"problem: {CASES}:Float64Design.sample_design returned a design that JSON does not give back unchanged:"
            " design['weight'] is np.float64(1.5) (numpy.float64), JSON gives back 1.5 (float)",
        ),
        (
            {"problem": f"{CASES}:TupleDesign"},
            f"problem: {CASES}:TupleDesign.sample_design returned a design that JSON does not give back unchanged:"
            " design['span'] is (1, 2) (tuple), JSON gives back [1, 2] (list)",
        ),
        (
            {"problem": f"{CASES}:TextLength"},
            f"problem: {CASES}:TextLength.default_length must be a positive int, got '424' (str)",
        ),
        (
            {"problem": f"{CASES}:NoEpisode"},
            f"problem: {CASES}:NoEpisode does not implement complexity, episode, mutate, n_params, sample_design, validate",
        ),
        (
            {"problem": f"{CASES}:BrokenMutation"},
            f"problem: {CASES}:BrokenMutation.mutate raised RuntimeError: mutation not written yet",
        ),
        ({"problem": f"{CASES}:Missing"}, f"problem: {CASES}:Missing: module '{CASES}' has no attribute 'Missing'"),
        (
            {"problem": "no_such_module:Problem"},
            "problem: no_such_module:Problem: cannot import module 'no_such_module'",
        ),
        ({"problem": "coopt.workers.learners.cmaes:CMAES"}, "problem: coopt.workers.learners.cmaes:CMAES is <class"),
        ({"problem": "walker9"}, "problem: unknown problem 'walker9'; known: evogym, rem2d, rem3d, robogrammar"),
        ({"problem": f"{CASES}:NoDefaults"}, f"learner: problem {CASES}:NoDefaults has no default_learner"),
        (
            {"problem": f"{CASES}:NoDefaults", "learner": "cmaes"},
            f"search: problem {CASES}:NoDefaults has no default_search",
        ),
        (
            {"learner": f"{CASES}:FloatAllowance"},
            f"learner: {CASES}:FloatAllowance.allowance must return a positive int of steps, got 400.0",
        ),
        ({"learner": "mppi"}, "learner: mppi cannot train problem rem2d: it lacks rollout_model"),
        ({"search": f"{CASES}:NotASearch"}, f"search: {CASES}:NotASearch is <class"),
        ({"search": "annealing"}, "search: unknown search 'annealing'; known: evogym_ga, mcts, tournament_ga"),
    ],
)
def test_a_plug_in_that_breaks_the_contract_is_refused_at_submission_naming_the_field(changes, message):
    with pytest.raises(SpecError) as err:
        validate(with_(**changes))
    assert str(err.value).startswith(message)
