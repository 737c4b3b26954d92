"""Budget strategies: how a run spends its total steps across designs.

- ``single_phase``: every design is trained at ``budget_per_design`` of the
  problem's default, on the chosen knob (``quantity`` or ``length``).
- ``retrain_end``: search at the reduced budget, then retrain the best design
  from scratch at full budget; the final retrain's cost is held back from the
  start so the run never exceeds its total.
- ``retrain_every_new_best``: search at the reduced budget; each new best
  design is retrained at full budget as it appears.
- ``successive_halving`` (asynchronous, as ASHA): every design starts at rung
  0 (``budget_per_design``); rung k trains at ``budget_per_design x eta^k``,
  capped at the full budget, which is the last rung. A design is promoted to
  the next rung as soon as it is in the top ``1/eta`` of the designs finished
  at its rung so far (``strategies/run.py`` decides it in canonical order).

Reduced values are ``int(fraction * default)``, as in the study.

Any strategy may add an ``early_stop`` rule (``strategies/early_stop/``) to its search
trainings.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from coopt.strategies.early_stop import EARLY_STOPS

Knob = Literal["quantity", "length"]
STRATEGY_NAMES = ("single_phase", "retrain_end", "retrain_every_new_best", "successive_halving")
DEFAULT_ETA = 3


@dataclass(frozen=True)
class Strategy:
    name: str
    budget_per_design: float
    knob: Knob = "quantity"
    eta: int | None = None  # successive_halving only; DEFAULT_ETA when not given
    early_stop: str | None = None

    def __post_init__(self) -> None:
        if self.name not in STRATEGY_NAMES:
            raise ValueError(f"unknown strategy {self.name!r}; known: {', '.join(STRATEGY_NAMES)}")
        if not 0.0 < self.budget_per_design <= 1.0:
            raise ValueError("budget_per_design must be in (0, 1]")
        if self.knob not in ("quantity", "length"):
            raise ValueError("knob must be 'quantity' or 'length'")
        if self.successive_halving:
            if self.eta is None:
                object.__setattr__(self, "eta", DEFAULT_ETA)
            if isinstance(self.eta, bool) or not isinstance(self.eta, int) or self.eta < 2:
                raise ValueError("eta must be an integer of at least 2")
            if self.budget_per_design >= 1.0:
                raise ValueError("budget_per_design must be below 1 for successive_halving (the last rung is 1)")
        elif self.eta is not None:
            raise ValueError(f"eta is only for successive_halving, not {self.name}")
        if self.early_stop is not None and self.early_stop not in EARLY_STOPS:
            raise ValueError(f"early_stop must be one of {', '.join(EARLY_STOPS)}, not {self.early_stop!r}")

    @property
    def label(self) -> str:
        return f"{self.name} @ {self.budget_per_design:g}"

    @property
    def retrains(self) -> bool:
        """Whether the run's quality comes from full-budget trainings after the search ones."""
        return self.name != "single_phase"

    @property
    def retrains_every_new_best(self) -> bool:
        return self.name == "retrain_every_new_best"

    @property
    def successive_halving(self) -> bool:
        return self.name == "successive_halving"

    def rung_fractions(self) -> list[float]:
        """Budget per design of each rung: [budget_per_design] except for successive_halving,
        whose rungs are B, B eta, B eta^2, ... while below 1, then 1 (rounded to 12 digits)."""
        if not self.successive_halving:
            return [self.budget_per_design]
        fractions, k = [], 0
        while (fraction := round(self.budget_per_design * self.eta**k, 12)) < 1.0:
            fractions.append(fraction)
            k += 1
        return [*fractions, 1.0]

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


def counts_for_quality(phase: str, rung_budget: float) -> bool:
    """Whether a row's best is its run's best of that phase: every search row (rung 0),
    and the retrain rows at the full budget (a successive-halving promotion to a lower
    rung is neither the search's measure nor the run's quality)."""
    return phase == "search" or rung_budget == 1.0
