"""Budget strategies: how a run spends its total steps across designs.

- ``single_phase``: every design is trained at ``budget_per_design`` of the
  problem's default, on the chosen knob (``quantity`` or ``length``).
- ``retrain_end``: search at the reduced budget, then retrain the best design
  from scratch at full budget; the final retrain's cost is held back from the
  start so the run never exceeds its total.
- ``retrain_every_new_best``: search at the reduced budget; each new best
  design is retrained at full budget as it appears.

Reduced values are ``int(budget_per_design * default)``, as in the study.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Knob = Literal["quantity", "length"]
STRATEGY_NAMES = ("single_phase", "retrain_end", "retrain_every_new_best")


@dataclass(frozen=True)
class Allowance:
    """What one training gets: quantity, episode length, and its step upper bound."""

    quantity: int
    length: int
    steps: int


@dataclass(frozen=True)
class Strategy:
    name: str
    budget_per_design: float
    knob: Knob = "quantity"

    def __post_init__(self) -> None:
        if self.name not in STRATEGY_NAMES:
            raise ValueError(f"unknown strategy {self.name!r}; known: {', '.join(STRATEGY_NAMES)}")
        if not 0.0 < self.budget_per_design <= 1.0:
            raise ValueError("budget_per_design must be in (0, 1]")
        if self.knob not in ("quantity", "length"):
            raise ValueError("knob must be 'quantity' or 'length'")

    @property
    def label(self) -> str:
        return f"{self.name} @ {self.budget_per_design:g}"

    @property
    def retrains(self) -> bool:
        return self.name != "single_phase"

    @property
    def retrains_every_new_best(self) -> bool:
        return self.name == "retrain_every_new_best"

    def reduced(self, quantity: int, length: int) -> tuple[int, int]:
        """(quantity, length) of a search task; raises if the knob rounds to zero."""
        if self.knob == "quantity":
            quantity = int(self.budget_per_design * quantity)
        else:
            length = int(self.budget_per_design * length)
        if quantity < 1 or length < 1:
            raise ValueError(
                f"budget_per_design {self.budget_per_design:g} leaves {self.knob} at 0 "
                f"for {self.label}"
            )
        return quantity, length
