"""The Search contract: ask/tell over designs.

A search hands out designs in batches (a generation, or a single design for
sequential searches) and is told the batch's fitnesses *in design order*, so
a run is reproducible whatever the number of workers or the order in which
tasks finish. A batch is asked only after the previous one has been told.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from coopt.envs.base import Design, Problem
from coopt.envs.params import Configurable


class Search(Configurable, ABC):
    """Its keyword parameters (a spec's ``search_params``) are its ``Params`` model."""

    name: str
    # Whether one ask/tell costs more than the coordinator's dispatch of a task (about 0.6 ms): the
    # coordinator then runs the search in a process apart from its loop, so asking it delays no other
    # run's dispatch (services/experiment/search_hosts.py). Its answers are the same either way.
    slow: ClassVar[bool] = False

    def __init__(self, problem: Problem, rng: np.random.Generator, **params: Any) -> None:
        super().__init__(**params)
        self.problem = problem
        self.rng = rng

    @abstractmethod
    def ask(self, budget_used: float) -> list[Design]:
        """The next batch of designs to train.

        ``budget_used`` is the fraction of the run's total steps already spent
        in search, for searches whose behaviour follows the budget.
        """

    @abstractmethod
    def tell(self, fitnesses: Sequence[float]) -> None:
        """Fitnesses of the last batch, in the order it was asked."""
