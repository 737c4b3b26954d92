"""Budget strategies: how a run spends its total steps across designs, one module each
(``single_phase``, ``retrain_end``, ``retrain_every_new_best``, ``successive_halving``);
``STRATEGIES`` maps the spec's names to them, :class:`Strategy` is one as a spec names it, and
:func:`on_quality_curve` says which rows make a run's quality.

Reduced values are ``int(fraction * default)``, as in the study. Any strategy may add an
``early_stop`` rule (``strategies/early_stop/``) to its search trainings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from coopt.envs.params import Params
from coopt.strategies.budget.base import BudgetStrategy
from coopt.strategies.budget.retrain_end import RetrainEnd
from coopt.strategies.budget.retrain_every_new_best import RetrainEveryNewBest
from coopt.strategies.budget.single_phase import SinglePhase
from coopt.strategies.budget.successive_halving import SuccessiveHalving
from coopt.strategies.early_stop import EARLY_STOPS, rule_params
from coopt.strategies.tasks import RETRAIN, SEARCH, Allowance

Knob = Literal["quantity", "length"]
STRATEGIES: Mapping[str, type[BudgetStrategy]] = {
    kind.name: kind for kind in (SinglePhase, RetrainEnd, RetrainEveryNewBest, SuccessiveHalving)
}
STRATEGY_NAMES = tuple(STRATEGIES)  # in the study's order, which the analysis keeps in its tables and legends


def configuration_label(strategy: str, budget_per_design: float) -> str:
    """The name a configuration (a strategy at a budget per design) goes by wherever a researcher
    reads it: the report's tables and legends, the status, the stream, the progress bar."""
    return f"{strategy} @ {budget_per_design:g}"


@dataclass(frozen=True)
class Strategy:
    """A budget strategy as a spec names it; what it does is its class's (``kind``)."""

    name: str
    budget_per_design: float
    knob: Knob = "quantity"
    eta: int | None = None  # successive_halving only; its DEFAULT_ETA when not given
    early_stop: str | None = None
    # the rule's options: a mapping or its Params model, kept as the model (its defaults when None)
    early_stop_params: Params | Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.name not in STRATEGY_NAMES:
            raise ValueError(f"unknown strategy {self.name!r}; known: {', '.join(STRATEGY_NAMES)}")
        if not 0.0 < self.budget_per_design <= 1.0:
            raise ValueError("budget_per_design must be in (0, 1]")
        if self.knob not in ("quantity", "length"):
            raise ValueError("knob must be 'quantity' or 'length'")
        object.__setattr__(self, "eta", self.kind.checked_eta(self))
        if self.early_stop is not None and self.early_stop not in EARLY_STOPS:
            raise ValueError(f"early_stop must be one of {', '.join(EARLY_STOPS)}, not {self.early_stop!r}")
        if self.early_stop is None:
            if self.early_stop_params is not None:
                raise ValueError("early_stop_params: only with early_stop, whose options they are")
        else:
            object.__setattr__(self, "early_stop_params", rule_params(self.early_stop, self.early_stop_params))

    @property
    def kind(self) -> type[BudgetStrategy]:
        return STRATEGIES[self.name]

    @property
    def label(self) -> str:
        return configuration_label(self.name, self.budget_per_design)

    def rung_fractions(self) -> list[float]:
        """Budget per design of each rung (one rung unless the strategy promotes)."""
        return self.kind.rung_fractions(self)

    @property
    def promotes(self) -> bool:
        """Whether designs climb rungs, each of its own allowance."""
        return len(self.rung_fractions()) > 1

    def rungs(self, quantity: int, length: int) -> list[tuple[int, int]]:
        """(quantity, length) of each rung; raises if the knob rounds to zero."""
        result = []
        for fraction in self.rung_fractions():
            q, n = quantity, length
            if self.knob == "quantity":
                q = int(fraction * quantity)
            else:
                n = int(fraction * length)
            if q < 1 or n < 1:
                raise ValueError(
                    f"budget_per_design {self.budget_per_design:g} leaves {self.knob} at 0 for {self.label}"
                )
            result.append((q, n))
        return result

    def reduced(self, quantity: int, length: int) -> tuple[int, int]:
        """(quantity, length) of a search task (rung 0); raises if the knob rounds to zero."""
        return self.rungs(quantity, length)[0]

    def for_run(
        self, search: Allowance, retrain: Allowance, rungs: Sequence[Allowance] = (), resumes: bool = False
    ) -> BudgetStrategy:
        """This strategy's state for one run (see :class:`BudgetStrategy`)."""
        return self.kind(self, search, retrain, rungs, resumes)


# Which rows make a run's quality, one rule for the engine, the store's run summaries, the status,
# the stream, the progress bar and the statistics: counts_for_quality and on_quality_curve take
# one row's values or a log's columns (numpy or pandas arrays, element by element) alike.


def counts_for_quality(phase: str, rung_budget: float) -> bool:
    """Whether a row's best is its run's best of that phase: every search row (rung 0),
    and the retrain rows at the full budget (a successive-halving promotion to a lower
    rung is neither the search's measure nor the run's quality)."""
    return (phase == SEARCH) | (rung_budget == 1.0)


def quality_phase(strategy: str) -> str:
    """The phase a run of ``strategy`` (its name) takes its quality from: the search's for a
    strategy that never retrains, the retrains' otherwise; a name the registry does not know
    (a log from elsewhere) retrains, as :class:`BudgetStrategy` does unless told otherwise. A
    variant's label ``strategy+early_stop`` (benchmarks/strategies.py keeps a strategy's early-stop
    variants apart that way) is its strategy's."""
    name = strategy.split("+", 1)[0]
    return RETRAIN if STRATEGIES.get(name, BudgetStrategy).retrains else SEARCH


def on_quality_curve(quality_from: str, phase: str, rung_budget: float) -> bool:
    """Whether a row counts for its run's quality: it is of the phase the quality comes from
    (``quality_from``, see :func:`quality_phase`) and its best is that phase's best: the search
    rows of ``single_phase``, the full-budget retrain rows of the other strategies (a two-phase
    strategy's quality is its retrained fitness, successive halving's its top rung)."""
    return (phase == quality_from) & counts_for_quality(phase, rung_budget)
