"""Params models: which class's model is trusted, the words a refusal is put in, and the registry's
refusals for a model and for a plain keyword constructor alike."""

from __future__ import annotations

import pytest
from pydantic import Field, ValidationError

from coopt.envs.params import Params, describe, params_model
from coopt.envs.registry import PROBLEMS
from coopt.envs.rem2d.problem import Rem2DParams, Rem2DProblem
from examples.custom_problem.planar_walker import PlanarWalker
from tests.gate import GatedRem2D


class Renamed(Rem2DProblem):
    """Rem2D under another class: its constructor, so its model, is Rem2D's."""


class Plain(Rem2DProblem):
    """A plug-in with a plain keyword constructor of its own."""

    def __init__(self, *, width: float) -> None:
        super().__init__()
        self.width = width


class Bounded(Params):
    rate: float = Field(0.5, gt=0, le=1)
    kind: str = "a"


def test_a_model_is_trusted_unless_a_constructor_below_it_may_take_other_params():
    assert params_model(Rem2DProblem) is Rem2DParams and params_model(Renamed) is Rem2DParams
    assert params_model(GatedRem2D) is None  # its own __init__ takes `gate` besides Rem2D's
    assert params_model(Plain) is None
    assert params_model(PlanarWalker) is PlanarWalker.Params


def test_a_refusal_names_each_field_under_its_prefix():
    with pytest.raises(ValidationError) as refused:
        Bounded(rate=0, kind=3, colour="red")
    assert describe(refused.value, "problem_params") == (
        "problem_params.rate: Input should be greater than 0; problem_params.kind: Input should be a valid string;"
        " problem_params.colour: unknown field"
    )
    assert describe(refused.value) == (
        "rate: Input should be greater than 0; kind: Input should be a valid string; colour: unknown field"
    )


def test_built_params_are_frozen_and_strict():
    params = Rem2DProblem(engine="pymunk", motor_gain=2).params
    assert params.engine == "pymunk" and type(params.motor_gain) is float  # an int is a number, as in JSON
    with pytest.raises(ValidationError):
        params.engine = "box2d"  # type: ignore[misc]
    assert type(Rem2DProblem(solver_iterations=30.0).params.solver_iterations) is int  # JSON Schema's integer
    for no_int in (30.5, "30", True):
        with pytest.raises(ValidationError):
            Rem2DProblem(solver_iterations=no_int)


def test_the_registry_names_the_field_for_a_model_and_for_a_plain_constructor():
    with pytest.raises(ValueError, match=r"^problem_params\.motor_gain: Input should be greater than 0$"):
        PROBLEMS.build("rem2d", motor_gain=0)
    with pytest.raises(ValueError, match=r"^problem_params: .*unexpected keyword argument 'colour'"):
        PROBLEMS.build("tests.test_params:Plain", width=1.0, colour="red")
    with pytest.raises(ValueError, match=r"^problem_params: .*missing 1 required keyword-only argument: 'width'"):
        PROBLEMS.build("tests.test_params:Plain")
    with pytest.raises(ValueError, match=r"^problem_params.colour: unknown field$"):  # passed on to Rem2D's model
        PROBLEMS.build("tests.gate:GatedRem2D", gate="g", colour="red")
