"""The keyword parameters of a problem, a learner or a search, as one typed model each.

A spec's ``problem_params``, ``learner_params`` and ``search_params`` are the
keyword arguments of the classes it names. Each shipped class states them once,
as a :class:`Params` model: the constructor validates with it (so a bad value
fails where the spec is checked, naming the field, not later inside a worker),
the model's field descriptions are the options' documentation, and the service
publishes its JSON Schema beside the spec's (so every option shows in ``/docs``).

Strict, as the spec itself is: ``true`` is no number and ``"4"`` no int, but
``4.0`` is the int 4, as JSON Schema counts it (the schema the service
publishes says ``integer``, which ``4.0`` is); a float field takes an int, as
JSON does; and an unknown key is refused rather than silently ignored. A
plug-in may declare a model the same way, or take plain keyword arguments.
"""

from __future__ import annotations

import types
from typing import Any, ClassVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator


def whole(value: Any) -> Any:
    """A float with no fractional part as the int it is (JSON Schema counts 3.0 an integer); anything else as given."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


def _takes_int(annotation: Any) -> bool:
    """An ``int`` field, or one that may be an int and not a float (``int | None``)."""
    if get_origin(annotation) in (Union, types.UnionType):
        options = get_args(annotation)
        return int in options and float not in options
    return annotation is int


class Params(BaseModel):
    """Base of every parameter model: strict, closed, frozen (a built object's options do not change)."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _whole_numbers(cls, data: Any) -> Any:
        """An int field's whole float as its int (see the module docstring)."""
        if not isinstance(data, dict):
            return data
        fields = cls.model_fields
        return {k: whole(v) if k in fields and _takes_int(fields[k].annotation) else v for k, v in data.items()}


class NoParams(Params):
    """The model of a class that takes no keyword parameters."""


class Configurable:
    """A class whose keyword parameters are its ``Params`` model, validated as it is built
    (a pydantic ValidationError, a ValueError, names each bad field) and kept as ``self.params``."""

    Params: ClassVar[type[Params]] = NoParams
    params: Params

    def __init__(self, **params: Any) -> None:
        self.params = self.Params(**params)


def params_model(cls: type) -> type[Params] | None:
    """The parameter model of a problem, learner or search class; None when it cannot be trusted:
    a constructor written below the class that set ``Params`` may take other parameters."""
    mro = cls.__mro__
    owner = next((i for i, c in enumerate(mro) if "Params" in vars(c)), None)
    constructor = next((i for i, c in enumerate(mro) if "__init__" in vars(c)), None)
    if owner is None or constructor is None or constructor < owner:
        return None
    return cls.Params  # type: ignore[attr-defined, no-any-return]


def describe(errors: ValidationError | list[Any], prefix: str = "") -> str:
    """Pydantic's errors as one line, each part starting with its field under ``prefix``
    (``learner_params.popsize: ...``); a model-wide error is the prefix's own."""
    if isinstance(errors, ValidationError):
        errors = errors.errors()
    lines = []
    for e in errors:
        field = ".".join(str(p) for p in (prefix, *e["loc"]) if p != "") or "spec"
        message = e["msg"]
        if e["type"] == "extra_forbidden":
            message = "unknown field"
        elif e["type"] == "literal_error":
            message = f"unknown {e['loc'][-1]} {e['input']!r}; known: {e['ctx']['expected']}"
        elif e["type"] == "value_error":
            message = message.removeprefix("Value error, ")
        lines.append(f"{field}: {message}")
    return "; ".join(lines)
