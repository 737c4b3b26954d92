"""``early_stop: curve``, learning-curve extrapolation: will this training end behind where
the others ended?"""

from __future__ import annotations

import numpy as np

from coopt.strategies.early_stop.base import MEDIAN_MIN_SAMPLES, EarlyStop, StopReference
from coopt.strategies.tasks import Charged


class CurveRule(EarlyStop):
    """A search task carries ``stop_final`` = (the search allowance, the median final fitness of
    the earlier batches' search trainings that were not stopped, once ``MEDIAN_MIN_SAMPLES`` of
    them ran); the worker stops a training whose best-so-far, extrapolated to the allowance
    (``coopt.workers.protocol.extrapolated_final``), falls below it. Until then no reference."""

    def __init__(self, horizon: int) -> None:
        super().__init__(horizon)
        self._finals: list[float] = []
        self._stop_final: tuple[int, float] | None = None

    @property
    def reference(self) -> StopReference:
        return StopReference(stop_final=self._stop_final)

    def new_batch(self) -> None:
        if len(self._finals) >= MEDIAN_MIN_SAMPLES:
            self._stop_final = (self.horizon, float(np.median(self._finals)))

    def observe(self, result: Charged) -> None:
        if not getattr(result, "stopped_early", False):
            self._finals.append(result.fitness)
