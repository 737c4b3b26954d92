"""``early_stop: gesp``, ``ctalatii`` and ``ctalatii_gesp``: the study's own early stopping
(its code's experiment mode "proposedmethod", ``src/NestedOptimization.py`` ``next_inner``; the
paper does not describe it).

A training's progress points are tested by their index (the worker's
``coopt.workers.protocol.IndexStop``): after a grace of ``grace_ratio`` x the run's
total steps (nothing tested), a point at ``cap_ratio`` x the run's total steps always stops;
between them GESP stops a training whose best so far is strictly below the reference's at
the same index shifted by the grace (``ref[i - g] > obs[i]``, g the index of the last point
in the grace), and CTALATII one whose best so far has not improved over the last part
(1 - ``reference_ratio``) of its points. ``ctalatii_gesp`` applies both.

GESP's reference is the best-so-far curve of the best search training of the earlier
batches that was not stopped (a stopped training, whatever stopped it, never is: the
study's ``check_if_best`` runs only for designs whose training was not stopped). Before
any such training there is none, and GESP stops nothing. A stopped training's fitness still
counts as its design's in the log and the run's best, as in the study's figures.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from pydantic import Field

from coopt.envs.params import Params
from coopt.strategies.early_stop.base import EarlyStop, StopReference
from coopt.strategies.tasks import Charged
from coopt.workers.protocol import IndexStop, study_best

# The study's constants (src/NestedOptimization.py L181-183).
GRACE_RATIO = 0.001  # esnof_min_time_ratio
CAP_RATIO = 0.05  # max_time_per_morph_ratio
REFERENCE_RATIO = 0.5  # ctalatii_reference_ratio


def ratio(default: float, description: str) -> Any:
    """A ratio option: a number in (0, 1]."""
    return Field(default, gt=0, le=1, description=description)


class GESPParams(Params):
    """The study's GESP, its constants the defaults."""

    grace_ratio: float = ratio(
        GRACE_RATIO,
        "a training's progress points at fewer than int(grace_ratio x total_steps) of its steps are its grace:"
        " nothing is tested there (the study's esnof_min_time_ratio)",
    )
    cap_ratio: float = ratio(
        CAP_RATIO,
        "a training's first progress point at int(cap_ratio x total_steps) of its steps or more stops it"
        " (the study's max_time_per_morph_ratio)",
    )


class CtalatiiParams(GESPParams):
    """The study's CTALATII, its constants the defaults."""

    reference_ratio: float = ratio(
        REFERENCE_RATIO,
        "at progress point i, stop when the best so far equals that at point int((i + 1) x reference_ratio) - 1"
        " (when above 0): no improvement over the last 1 - reference_ratio of the points"
        " (the study's ctalatii_reference_ratio)",
    )


class CtalatiiGESPParams(CtalatiiParams):
    """The study's CTALATII and GESP together (either stops; GESP is tested first), its constants the defaults."""


class StudyRule(EarlyStop):
    """The study's rules: a search task carries an :class:`IndexStop` with the run's grace and
    cap in steps and, for GESP, the reference curve of the earlier batches (see the module
    docstring)."""

    gesp: ClassVar[bool] = True  # whether it tests GESP; CTALATII when its params have a reference_ratio
    params: GESPParams

    def __init__(self, horizon: int, total_steps: int, params: GESPParams | None = None) -> None:
        super().__init__(horizon, total_steps, params)
        self.grace_steps = int(total_steps * self.params.grace_ratio)  # the study's int(max_frames * ratio)
        self.cap_steps = int(total_steps * self.params.cap_ratio)
        self._best = -math.inf
        self._best_curve: tuple[float, ...] = ()  # the best unstopped training's, as results are committed
        self._reference: tuple[float, ...] = ()  # the one the current batch carries

    @property
    def reference(self) -> StopReference:
        return StopReference(
            stop_index=IndexStop(
                self.grace_steps,
                self.cap_steps,
                gesp=self._reference if self.gesp else None,
                ctalatii=self.params.reference_ratio if isinstance(self.params, CtalatiiParams) else None,
            )
        )

    def new_batch(self) -> None:
        self._reference = self._best_curve

    def observe(self, result: Charged) -> None:
        if not self.gesp or getattr(result, "stopped_early", False) or not result.fitness > self._best:
            return
        self._best = result.fitness
        best: list[float] = []
        for _, value in getattr(result, "curve", None) or []:
            best.append(study_best(best[-1] if best else None, float(value)))
        self._best_curve = tuple(best)


class GESPRule(StudyRule):
    Params = GESPParams


class CtalatiiRule(StudyRule):
    Params = CtalatiiParams
    gesp = False


class CtalatiiGESPRule(StudyRule):
    Params = CtalatiiGESPParams
