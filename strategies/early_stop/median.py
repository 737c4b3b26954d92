"""``early_stop: median``, the median stopping rule (as Ray Tune's ``MedianStoppingRule``):
is this training behind the others at this point?"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import Field

from coopt.envs.params import Params
from coopt.strategies.early_stop.base import MEDIAN_MIN_SAMPLES, EarlyStop, StopReference
from coopt.strategies.tasks import Charged


class MedianParams(Params):
    """The median stopping rule's settings (Ray Tune's MedianStoppingRule's default)."""

    min_samples: int = Field(
        MEDIAN_MIN_SAMPLES,
        ge=1,
        description="earlier search trainings with a value at a step count before it has a reference"
        " (Ray Tune's min_samples_required)",
    )


def median_reference(
    curves: Sequence[Sequence[Sequence[float]]], min_samples: int = MEDIAN_MIN_SAMPLES
) -> tuple[tuple[int, float], ...]:
    """The median stopping rule's reference: at each step count where any curve has a
    point, the median of every curve's best-so-far there (a curve holds its last value
    after its last point; a curve whose first point is later has no value yet), kept
    where at least ``min_samples`` curves have a value."""
    curves = [np.asarray(c, dtype=float) for c in curves if len(c)]
    if len(curves) < min_samples:
        return ()
    points = np.unique(np.concatenate([c[:, 0] for c in curves]))
    values = np.full((len(curves), len(points)), np.nan)
    for i, c in enumerate(curves):
        at = np.searchsorted(c[:, 0], points, side="right") - 1
        values[i] = np.where(at >= 0, c[np.clip(at, 0, None), 1], np.nan)
    counts = (~np.isnan(values)).sum(axis=0)
    keep = counts >= min_samples
    medians = np.nanmedian(values[:, keep], axis=0) if keep.any() else np.zeros(0)
    return tuple((int(t), float(m)) for t, m in zip(points[keep], medians))


class MedianRule(EarlyStop):
    """A search task carries ``stop_below``: at step counts t, the median of the best-so-far
    curves of the search trainings of the run's earlier batches, where at least ``min_samples``
    of them have a value; the worker stops a training whose best-so-far is strictly below it.
    The first batch carries an empty reference: it records curves but is never stopped."""

    Params = MedianParams
    params: MedianParams

    def __init__(self, horizon: int, total_steps: int, params: MedianParams | None = None) -> None:
        super().__init__(horizon, total_steps, params)
        self._curves: list[Sequence[Sequence[float]]] = []
        self._stop_below: tuple[tuple[int, float], ...] = ()

    @property
    def reference(self) -> StopReference:
        return StopReference(stop_below=self._stop_below)

    def new_batch(self) -> None:
        self._stop_below = median_reference(self._curves, self.params.min_samples)

    def observe(self, result: Charged) -> None:
        self._curves.append(getattr(result, "curve", None) or [])
