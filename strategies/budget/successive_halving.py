"""``successive_halving`` (asynchronous, as ASHA): every design starts at rung 0
(``budget_per_design``); rung k trains at ``budget_per_design x eta^k``, capped at the full
budget, which is the last rung. A design is promoted to the next rung as soon as it is in
the top ``1/eta`` of the designs finished at its rung so far."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from coopt.strategies.budget.base import BudgetStrategy
from coopt.strategies.tasks import Allowance, Charged, PlannedTask, Triggered

if TYPE_CHECKING:
    from coopt.envs.base import Design
    from coopt.strategies.budget import Strategy

DEFAULT_ETA = 3


class SuccessiveHalving(BudgetStrategy):
    """Promotions are decided at commit time: each committed rung-k row joins its rung's
    list; the designs in the top ``floor(n_k / eta)`` of that list (fitness, then design id)
    that were not promoted yet are promoted to rung k+1, placed in canonical order right
    after the row that triggered them. Since commits happen in canonical order, promotions
    do not depend on which task finished first.

    Promotions always use the design's search seed: where the learner can resume
    (``resumes``: CMA-ES, DE and PPO on the quantity knob) a promotion continues the previous
    rung's training from the state in its result and is charged only its new steps;
    otherwise it trains again from the start with the search seed (which replays and
    continues the previous rung on a deterministic problem) and is charged in full. Rows of
    rung 0 are phase ``search`` (the search is told their fitness, so its selection compares
    every design at the same budget), higher rungs phase ``retrain``; the run's quality is
    the best fitness at the top rung (the full budget), as a retrain's is for the two-phase
    strategies.
    """

    name = "successive_halving"

    def __init__(
        self, strategy: Strategy, search: Allowance, retrain: Allowance, rungs: Sequence[Allowance], resumes: bool
    ) -> None:
        """``rungs``: each rung's allowance (cumulative, rung 0 = ``search``, the last = ``retrain``);
        ``resumes``: whether a promotion continues the previous rung's training."""
        super().__init__(strategy, search, retrain, rungs, resumes)
        if len(rungs) < 2 or rungs[0] != search:
            raise ValueError("successive_halving needs its rungs, from the search allowance up")
        self.rungs = list(rungs)
        self.resumes = resumes
        self.eta: int = strategy.eta  # type: ignore[assignment]  # checked_eta made it an int
        self.fractions = strategy.rung_fractions()
        # what a promotion to rung k costs (rung 0: the search training), and the most a task at rung k may still trigger
        self.rung_cost = [rungs[0].steps] + [r.steps - (p.steps if resumes else 0) for p, r in zip(rungs, rungs[1:])]
        self._chain = [sum(self.rung_cost[k + 1 :]) for k in range(len(rungs))]
        # per rung, the committed (fitness, design id, design, resume state, eligible), and the designs promoted
        self._rows: list[list[tuple[float, int, Design, Any, bool]]] = [[] for _ in rungs]
        self._promoted: list[set[int]] = [set() for _ in rungs]

    @classmethod
    def checked_eta(cls, strategy: Strategy) -> int | None:
        eta = DEFAULT_ETA if strategy.eta is None else strategy.eta
        if isinstance(eta, bool) or not isinstance(eta, int) or eta < 2:
            raise ValueError("eta must be an integer of at least 2")
        if round(strategy.budget_per_design, 12) >= 1.0:  # as the rungs round it (rung_fractions)
            raise ValueError("budget_per_design must be below 1 for successive_halving (the last rung is 1)")
        return eta

    @classmethod
    def rung_fractions(cls, strategy: Strategy) -> list[float]:
        """B, B eta, B eta^2, ... while below 1, then 1 (rounded to 12 digits)."""
        fractions, k = [], 0
        while (fraction := round(strategy.budget_per_design * strategy.eta**k, 12)) < 1.0:  # type: ignore[operator]
            fractions.append(fraction)
            k += 1
        return [*fractions, 1.0]

    @property
    def one_design(self) -> int:
        return sum(self.rung_cost)

    def may_add(self, task: PlannedTask) -> int:
        return self._chain[task.rung]

    def rung_budget(self, phase: str, rung: int) -> float:
        return self.fractions[rung]

    def sends_resume(self, rung: int) -> bool:
        return self.resumes and rung + 1 < len(self.rungs)

    def triggers(self, task: PlannedTask, result: Charged, is_new_best: bool) -> list[Triggered]:
        """Promote the rung's top 1/eta not promoted yet.

        A training stopped early is never promoted (it lost to the early-stop rule, and
        resuming it would need the steps it skipped), nor, when promotions resume, one whose
        result carries no resumable state (a failed training): neither could be charged only
        the new steps of its promotion. Both still count in the rung's size.
        """
        rung = task.rung
        if rung + 1 == len(self.rungs):
            return []
        rows = self._rows[rung]
        state = getattr(result, "resume", None)
        eligible = not getattr(result, "stopped_early", False) and (not self.resumes or state is not None)
        rows.append((result.fitness, task.design_id, task.design, state, eligible))
        top = sorted(rows, key=lambda r: (-r[0], r[1]))[: len(rows) // self.eta]
        full = self.rungs[rung + 1]
        allowance = Allowance(full.quantity, full.length, self.rung_cost[rung + 1])
        promotions = []
        for _, design_id, design, resume, promotable in top:
            if design_id in self._promoted[rung]:
                continue
            self._promoted[rung].add(design_id)
            if promotable:
                promotions.append(Triggered(design_id, design, allowance, rung + 1, resume if self.resumes else None))
        return promotions
