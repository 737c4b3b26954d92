"""The terminal progress bar of ``coopt run`` and ``coopt submit --wait``.

Both feed it the same events (an ``evaluation`` per committed row, a
``run_finished`` per run), the engine's in-process and the service's over
Server-Sent Events, so the two commands show the same bar.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tqdm import tqdm

from strategies.budget import Strategy


def row_strategy(row: Mapping[str, Any]) -> Strategy:
    return Strategy(row["strategy"], row["budget_per_design"])


def on_quality_curve(row: Mapping[str, Any]) -> bool:
    """Whether a row counts for its run's quality: search rows of ``single_phase``,
    retrain rows of the two-phase strategies (a two-phase strategy's quality is
    its retrained fitness; the same rule as :mod:`services.analysis`)."""
    return (row["phase"] == "retrain") == row_strategy(row).retrains


class ProgressBar:
    """Steps used over all runs, with the best quality so far per configuration."""

    def __init__(self, name: str, total_steps: int, enabled: bool = True) -> None:
        self._bar = tqdm(total=total_steps, unit="step", unit_scale=True, disable=not enabled, desc=name)
        self._best: dict[str, float] = {}

    def on_event(self, kind: str, data: Mapping[str, Any]) -> None:
        if kind == "evaluation":
            self._bar.update(data["steps"])
            if on_quality_curve(data):
                label = row_strategy(data).label
                self._best[label] = max(self._best.get(label, float("-inf")), data["fitness"])
                self._bar.set_postfix_str(", ".join(f"{k}: {v:.3g}" for k, v in self._best.items()))
        elif kind == "run_finished":
            self._bar.update(data["unused_steps"])

    def close(self) -> None:
        self._bar.close()
