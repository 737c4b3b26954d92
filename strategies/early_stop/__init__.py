"""Early-stop rules, one module each; ``RULES`` maps the spec's ``early_stop`` names to them."""

from __future__ import annotations

from collections.abc import Mapping

from coopt.strategies.early_stop.base import EarlyStop
from coopt.strategies.early_stop.curve import CurveRule
from coopt.strategies.early_stop.median import MedianRule

RULES: Mapping[str, type[EarlyStop]] = {"median": MedianRule, "curve": CurveRule}
EARLY_STOPS = tuple(RULES)


def early_stop_rule(name: str | None, horizon: int) -> EarlyStop:
    """The rule ``name`` for one run (None: no early stopping); see :class:`EarlyStop`."""
    return (EarlyStop if name is None else RULES[name])(horizon)
