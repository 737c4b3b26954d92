"""``retrain_end``: search at the reduced budget, then retrain the best design from scratch
at full budget."""

from __future__ import annotations

from coopt.strategies.budget.base import BudgetStrategy


class RetrainEnd(BudgetStrategy):
    """The final retrain's cost is held back from the start (``one_design`` counts it once for
    the next search task, not for every planned one), so the run never exceeds its total; the
    retrain is planned once every search result is in, and committed last."""

    name = "retrain_end"
    final_retrain = True
