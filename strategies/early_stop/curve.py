"""``early_stop: curve``, learning-curve extrapolation: will this training end behind where
the others ended?"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from coopt.envs.params import Params
from coopt.strategies.early_stop.base import MEDIAN_MIN_SAMPLES, EarlyStop, StopReference
from coopt.strategies.tasks import Charged


class CurveParams(Params):
    """Learning-curve extrapolation's settings."""

    min_samples: int = Field(
        MEDIAN_MIN_SAMPLES,
        ge=1,
        description="earlier search trainings that ran in full before there is a reference (their median final)",
    )


class CurveRule(EarlyStop):
    """A search task carries ``stop_final`` = (the search allowance, the median final fitness of
    the earlier batches' search trainings that were not stopped, once ``min_samples`` of them
    ran); the worker stops a training whose best-so-far, extrapolated to the allowance
    (``coopt.workers.protocol.extrapolated_final``), falls below it. Until then no reference."""

    Params = CurveParams
    params: CurveParams

    def __init__(self, horizon: int, total_steps: int, params: CurveParams | None = None) -> None:
        super().__init__(horizon, total_steps, params)
        self._finals: list[float] = []
        self._stop_final: tuple[int, float] | None = None

    @property
    def reference(self) -> StopReference:
        return StopReference(stop_final=self._stop_final)

    def new_batch(self) -> None:
        if len(self._finals) >= self.params.min_samples:
            self._stop_final = (self.horizon, float(np.median(self._finals)))

    def observe(self, result: Charged) -> None:
        if not getattr(result, "stopped_early", False):
            self._finals.append(result.fitness)
