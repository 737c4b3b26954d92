"""The interface of an early-stop rule, as Optuna's pruners: what the run scheduler asks of
it, so that it never branches on a rule's name.

A rule sees every committed search result (``observe``) and, when the search asks for a
new batch, every earlier batch is committed, so it recomputes the reference then
(``new_batch``); each search task of the batch carries that reference (``reference``), and
the worker stops the training at its first progress point that fails it
(``coopt.workers.protocol.stop_predicate``), returning what it reached with the steps it
used. So the reference never depends on finishing order. Retrains and promotions are never
stopped (they are the designs the search chose). This base rule is a run's without
``early_stop``: it carries no reference and stops nothing.

A rule's options (a spec's ``early_stop_params``) are its ``Params`` model
(``coopt.envs.params``), validated when the spec is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from coopt.envs.params import NoParams, Params
from coopt.strategies.tasks import Charged
from coopt.workers.protocol import IndexStop

MEDIAN_MIN_SAMPLES = 3  # as Ray Tune's MedianStoppingRule(min_samples_required=3)


@dataclass(frozen=True)
class StopReference:
    """What a search task carries for the worker's stopping test; None: that test is off."""

    stop_below: tuple[tuple[int, float], ...] | None = None
    stop_final: tuple[int, float] | None = None
    stop_index: IndexStop | None = None


NO_REFERENCE = StopReference()


class EarlyStop:
    Params: ClassVar[type[Params]] = NoParams

    def __init__(self, horizon: int, total_steps: int, params: Params | None = None) -> None:
        """``horizon``: the steps of a search training run in full (its allowance);
        ``total_steps``: the run's; ``params``: the rule's options (its defaults when None)."""
        self.horizon = horizon
        self.total_steps = total_steps
        self.params = self.Params() if params is None else params

    @property
    def reference(self) -> StopReference:
        """The reference the current batch's search tasks carry."""
        return NO_REFERENCE

    def new_batch(self) -> None:
        """Every earlier batch is committed: what they told is final."""

    def observe(self, result: Charged) -> None:
        """A committed search training's result."""
