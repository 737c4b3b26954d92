"""``retrain_every_new_best``: search at the reduced budget; each new best design is retrained
at full budget as it appears."""

from __future__ import annotations

from coopt.strategies.budget.base import BudgetStrategy
from coopt.strategies.tasks import SEARCH, Charged, PlannedTask, Triggered


class RetrainEveryNewBest(BudgetStrategy):
    """Any search task may turn out a new best, so each planned one may still add a retrain."""

    name = "retrain_every_new_best"

    def may_add(self, task: PlannedTask) -> int:
        return self.retrain.steps if task.phase == SEARCH else 0

    def triggers(self, task: PlannedTask, result: Charged, is_new_best: bool) -> list[Triggered]:
        if task.phase == SEARCH and is_new_best:
            return [Triggered(task.design_id, task.design, self.retrain)]
        return []
