"""The Problem contract, checked on a live instance before anything runs.

A plug-in problem that breaks the contract must fail at submission with a
message naming what is wrong, not later inside a Ray worker. The class shape
(subclass of :class:`~coopt.envs.base.Problem`, every abstract method implemented)
is checked where the name is resolved (:mod:`coopt.envs.plugins`); this module
checks what only an instance shows:

- the class attributes have the documented types (``name`` and the units are
  text, ``default_quantity`` and ``default_length`` positive integers,
  ``failure_fitness`` a finite number, the defaults text and a mapping);
- one design drawn with ``sample_design`` (seed 0) and one ``mutate`` of it
  are mappings with text keys that survive ``json.dumps`` / ``json.loads``
  unchanged, in value and in type (designs travel in tasks, SQLite and
  Parquet as JSON: a tuple comes back a list, a numpy scalar is refused by
  ``json`` or - ``np.float64``, a ``float`` subclass - comes back a ``float``,
  so a resumed run or a worker would hold another design than the search
  made), pass ``validate``, and give a
  :class:`~coopt.envs.base.Complexity` of integers and a text ``design_key``;
- and, with :func:`check_view`, that the problem has the view its learner trains
  through (``Learner.requires``).

The same check runs for the shipped problems, so it is exercised on every
spec; it costs one sample and one mutation.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from coopt.envs.base import Complexity, Problem


class ContractError(ValueError):
    """A problem instance that breaks the Problem contract; the message says where (the caller adds the field)."""


def check_problem(problem: Problem, label: str) -> None:
    """Raise :class:`ContractError` naming the first broken rule of ``problem`` (spelled ``label``)."""
    _check_attributes(problem, label)
    rng = np.random.default_rng(0)
    design = _call(label, "sample_design", problem.sample_design, rng)
    _check_design(problem, label, "sample_design", design)
    child = _call(label, "mutate", problem.mutate, design, rng)
    _check_design(problem, label, "mutate", child)


def check_view(problem: Problem, label: str, learner: str, requires: tuple[str, ...]) -> None:
    """Raise :class:`ContractError` if ``problem`` lacks an attribute of the view ``learner`` trains through."""
    missing = [attribute for attribute in requires if not hasattr(problem, attribute)]
    if missing:
        raise ContractError(
            f"{learner} cannot train problem {label}: it lacks {', '.join(missing)} (the view of a problem {learner} uses)"
        )


def _check_attributes(problem: Problem, label: str) -> None:
    for attribute, check, expected in (
        ("name", _is_text, "a non-empty str"),
        ("quantity_unit", _is_text, "a non-empty str"),
        ("step_unit", _is_text, "a non-empty str"),
        ("default_quantity", _is_positive_int, "a positive int"),
        ("default_length", _is_positive_int, "a positive int"),
        ("failure_fitness", _is_finite_number, "a finite float"),
        ("default_learner", _is_optional_text, "a learner name (str) or None"),
        ("default_search", _is_optional_text, "a search name (str) or None"),
        ("default_search_params", _is_text_mapping, "a mapping of str keys"),
    ):
        if not hasattr(problem, attribute):
            raise ContractError(f"{label}.{attribute} is missing: the class must set it to {expected}")
        value = getattr(problem, attribute)
        if not check(value):
            raise ContractError(f"{label}.{attribute} must be {expected}, got {value!r} ({type(value).__name__})")


def _check_design(problem: Problem, label: str, method: str, design: Any) -> None:
    where = f"{label}.{method}"
    if not isinstance(design, Mapping) or not all(isinstance(k, str) for k in design):
        raise ContractError(f"{where} must return a design: a dict with str keys, got {type(design).__name__}")
    try:
        text = json.dumps(design, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ContractError(f"{where} returned a design that is not JSON ({err})") from None
    change = _first_change(design, json.loads(text), "design")
    if change is not None:
        raise ContractError(
            f"{where} returned a design that JSON does not give back unchanged: {change} (designs travel as JSON:"
            " build them of dict, list, str, int, float, bool and None, e.g. float(x), int(n), array.tolist())"
        )
    _call(label, "validate", problem.validate, design)
    complexity = _call(label, "complexity", problem.complexity, design)
    if not (
        isinstance(complexity, Complexity)
        and _is_int(complexity.value)
        and isinstance(complexity.detail, Mapping)
        and all(isinstance(k, str) and _is_int(v) for k, v in complexity.detail.items())
    ):
        raise ContractError(
            f"{label}.complexity must return coopt.envs.base.Complexity(value: int, detail: dict[str, int]), got {complexity!r}"
        )
    key = _call(label, "design_key", problem.design_key, design)
    if not _is_text(key):
        raise ContractError(f"{label}.design_key must return a non-empty str, got {key!r}")


def _first_change(value: Any, back: Any, path: str) -> str | None:
    """Where ``value`` and ``back`` (its JSON round trip) first differ, in value or in type,
    in words; None if nowhere. Types count: ``np.float64(0.5) == 0.5``, yet only the float
    is what every reader of the stored design gets."""
    if type(value) is not type(back):
        return f"{path} is {value!r} ({_type_name(value)}), JSON gives back {back!r} ({_type_name(back)})"
    if isinstance(value, dict):
        if set(value) != set(back):
            return f"{path} has keys {list(value)!r}, JSON gives back {list(back)!r}"
        changes = (_first_change(item, back[key], f"{path}[{key!r}]") for key, item in value.items())
    elif isinstance(value, list):
        changes = (_first_change(item, again, f"{path}[{i}]") for i, (item, again) in enumerate(zip(value, back)))
    else:
        return None if value == back else f"{path} is {value!r}, JSON gives back {back!r}"
    return next((change for change in changes if change is not None), None)


def _type_name(value: object) -> str:
    kind = type(value)
    return kind.__qualname__ if kind.__module__ == "builtins" else f"{kind.__module__}.{kind.__qualname__}"


def _call(label: str, method: str, function: Callable[..., Any], *args: Any) -> Any:
    try:
        return function(*args)
    except Exception as err:  # noqa: BLE001 - whatever the plug-in raises is reported, not propagated
        raise ContractError(f"{label}.{method} raised {type(err).__name__}: {err}") from None


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_positive_int(value: object) -> bool:
    return _is_int(value) and value >= 1  # type: ignore[operator]


def _is_finite_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_text(value: object) -> bool:
    return isinstance(value, str) and bool(value.strip())


def _is_optional_text(value: object) -> bool:
    return value is None or _is_text(value)


def _is_text_mapping(value: object) -> bool:
    return isinstance(value, Mapping) and all(isinstance(k, str) for k in value)
