"""The interface of a budget strategy, as Ray Tune's ``TrialScheduler``: what the run
scheduler (``strategies/run.py``) asks of it, so that it never branches on a strategy's name.

A subclass says, for the spec, whether the run's quality comes from retrains and what
budget each rung trains at; and, for one run (an instance per run, holding that run's
state), what a search training costs at most with all it may trigger, what a planned
task may still add to the run's charge, what a committed row triggers, and whether a
final retrain is planned. The scheduler stays exact with these alone: a search task is
dispatched only when ``one_design`` fits under the charge bound of everything planned.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

from coopt.strategies.tasks import SEARCH, Allowance, Charged, PlannedTask, Triggered

if TYPE_CHECKING:
    from coopt.strategies.budget import Strategy


class BudgetStrategy:
    name: ClassVar[str]
    """The name a spec gives it (``STRATEGIES``' key), as the log's ``strategy`` column holds it."""
    retrains: ClassVar[bool] = True
    """Whether the run's quality comes from full-budget trainings after the search ones."""
    final_retrain: ClassVar[bool] = False
    """Whether the run ends with one retrain of the best search design, planned once every
    search result is in (its cost is held back in ``one_design`` from the start)."""

    def __init__(
        self, strategy: Strategy, search: Allowance, retrain: Allowance, rungs: Sequence[Allowance], resumes: bool
    ) -> None:
        """``search``: a search training's allowance (rung 0); ``retrain``: the full budget's;
        ``rungs`` and ``resumes``: see :class:`~coopt.strategies.budget.successive_halving.SuccessiveHalving`."""
        self.strategy = strategy
        self.search = search
        self.retrain = retrain

    # ---- for the spec ---------------------------------------------------------------

    @classmethod
    def checked_eta(cls, strategy: Strategy) -> int | None:
        """The strategy's ``eta`` once checked (None: it has no rungs); raises ValueError."""
        if strategy.eta is not None:
            raise ValueError(f"eta is only for successive_halving, not {strategy.name}")
        return None

    @classmethod
    def rung_fractions(cls, strategy: Strategy) -> list[float]:
        """Budget per design of each rung: one rung, the search's."""
        return [strategy.budget_per_design]

    # ---- for one run ----------------------------------------------------------------

    @property
    def one_design(self) -> int:
        """The most one more search training may cost the run, with everything it may trigger
        (the spec checks that the total allows one)."""
        return self.search.steps + (self.retrain.steps if self.retrains else 0)

    def may_add(self, task: PlannedTask) -> int:
        """The most a planned, uncommitted task may still add to the run once it commits."""
        return 0

    def rung_budget(self, phase: str, rung: int) -> float:
        """The fraction of the full budget per design a task of ``phase`` at ``rung`` trains at."""
        return self.strategy.budget_per_design if phase == SEARCH else 1.0

    def sends_resume(self, rung: int) -> bool:
        """Whether a training at ``rung`` may be continued later, so its result carries its state."""
        return False

    def triggers(self, task: PlannedTask, result: Charged, is_new_best: bool) -> list[Triggered]:
        """What committing ``result`` triggers, in canonical order right after its row;
        ``is_new_best``: at the row's phase and rung."""
        return []
