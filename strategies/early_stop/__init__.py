"""Early-stop rules, one module each (the study's three, which share their tests, in
``study.py``); ``RULES`` maps the spec's ``early_stop`` names to them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from coopt.envs.params import Params, describe
from coopt.strategies.early_stop.base import EarlyStop
from coopt.strategies.early_stop.curve import CurveRule
from coopt.strategies.early_stop.median import MedianRule
from coopt.strategies.early_stop.study import CtalatiiGESPRule, CtalatiiRule, GESPRule

RULES: Mapping[str, type[EarlyStop]] = {
    "median": MedianRule,
    "curve": CurveRule,
    "gesp": GESPRule,
    "ctalatii": CtalatiiRule,
    "ctalatii_gesp": CtalatiiGESPRule,
}
EARLY_STOPS = tuple(RULES)


def rule_params(name: str, params: Params | Mapping[str, Any] | None) -> Params:
    """The options of rule ``name``, validated by its model (its defaults when None); a
    ValueError names each bad one under ``early_stop_params``."""
    model = RULES[name].Params
    if type(params) is model:
        return params
    try:
        return model(**dict(params or {}))
    except ValidationError as err:
        raise ValueError(describe(err, "early_stop_params")) from None


def early_stop_rule(name: str | None, horizon: int, total_steps: int, params: Params | None = None) -> EarlyStop:
    """The rule ``name`` for one run (None: no early stopping) with its options; see :class:`EarlyStop`.
    ``horizon``: a search training's allowance; ``total_steps``: the run's."""
    return (EarlyStop if name is None else RULES[name])(horizon, total_steps, params)
