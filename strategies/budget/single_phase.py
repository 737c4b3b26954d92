"""``single_phase``: every design is trained once, at ``budget_per_design`` of the problem's
default on the chosen knob; the run's quality is its best search training."""

from __future__ import annotations

from coopt.strategies.budget.base import BudgetStrategy


class SinglePhase(BudgetStrategy):
    """Search only: nothing is retrained, so a search training costs its allowance alone."""

    name = "single_phase"
    retrains = False
