"""The terminal progress bar of ``coopt run`` and ``coopt submit --wait``.

Both feed it the same events (an ``evaluation`` per committed row, a
``run_finished`` per run), the engine's in-process and the service's over
Server-Sent Events, so the two commands show the same bar.

On a terminal it is a tqdm bar; in a Jupyter kernel (``coopt.run`` from a
notebook) it is ``tqdm.auto``'s widget. When stderr is a file or a pipe (a
cluster job's log), a redrawn bar would write a line per task, so it writes
one plain line at most every ``LOG_EVERY_S`` seconds (and a last one at the
end) instead.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any, TextIO

from tqdm import tqdm
from tqdm.auto import tqdm as auto_tqdm

from coopt.strategies.budget import configuration_label, on_quality_curve, quality_phase

LOG_EVERY_S = 10.0


def in_notebook() -> bool:
    """Whether this process is a Jupyter kernel, decided as ``tqdm.autonotebook`` decides it
    (its stderr is not a terminal, yet a bar is what the reader wants)."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


class ProgressBar:
    """Steps used over all runs, with the best quality so far per configuration.

    A spec's ``total_steps`` is each run's budget, so the bar's total is ``runs``
    x ``steps_per_run`` and it says so (``2 runs x 20,000``): a total twice the
    spec's number, unexplained, reads as a wrong budget."""

    def __init__(
        self, name: str, runs: int, steps_per_run: int, enabled: bool = True, stream: TextIO | None = None
    ) -> None:
        self._stream = stream or sys.stderr
        self._enabled = enabled
        notebook = stream is None and in_notebook()
        self._terminal = notebook or self._stream.isatty()
        self._name, self._total = name, runs * steps_per_run
        self._budget = f"{runs:,} run{'' if runs == 1 else 's'} x {steps_per_run:,}"
        options = {
            "total": self._total,
            "unit": "step",
            "unit_scale": True,
            "desc": f"{name} [{self._budget} steps]",
            "disable": not (enabled and self._terminal),
        }
        self._bar = auto_tqdm(**options) if notebook else tqdm(file=self._stream, **options)
        self._best: dict[str, float] = {}
        self._done = 0
        self._logged_at = time.monotonic()

    def on_event(self, kind: str, data: Mapping[str, Any]) -> None:
        if kind == "evaluation":
            if on_quality_curve(quality_phase(data["strategy"]), data["phase"], data["rung_budget"]):
                label = configuration_label(data["strategy"], data["budget_per_design"])
                self._best[label] = max(self._best.get(label, float("-inf")), data["fitness"])
                self._bar.set_postfix_str(self._bests(), refresh=False)
            self._advance(data["steps"])
        elif kind == "run_finished":
            self._advance(data["unused_steps"])

    def close(self) -> None:
        self._bar.close()
        if self._enabled and not self._terminal:
            self._log_line()

    def _advance(self, steps: int) -> None:
        self._done += steps
        self._bar.update(steps)
        if self._enabled and not self._terminal and time.monotonic() - self._logged_at >= LOG_EVERY_S:
            self._log_line()

    def _bests(self) -> str:
        return ", ".join(f"{k}: {v:.3g}" for k, v in self._best.items())

    def _log_line(self) -> None:
        self._logged_at = time.monotonic()
        share = self._done / self._total if self._total else 1.0
        best = f"; best {self._bests()}" if self._best else ""
        print(
            f"{self._name}: {share:.0%} ({self._done:,} / {self._total:,} steps = {self._budget}){best}",
            file=self._stream,
            flush=True,
        )
