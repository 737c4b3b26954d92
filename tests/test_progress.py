"""The progress output of coopt run / submit --wait when stderr is a log file, not a terminal."""

from __future__ import annotations

import io

from coopt.services.client import progress
from coopt.services.client.progress import ProgressBar


def row(steps: int, fitness: float, **changes) -> dict:
    return {
        "steps": steps,
        "fitness": fitness,
        "phase": "search",
        "strategy": "single_phase",
        "budget_per_design": 1.0,
        "rung_budget": 1.0,
        **changes,
    }


def test_a_log_file_gets_a_line_at_most_every_interval_not_a_redraw_per_task():
    log = io.StringIO()
    bar = ProgressBar("exp", 2, 1_000_000, stream=log)
    for i in range(1000):
        bar.on_event("evaluation", row(1000, float(i)))
    bar.on_event("run_finished", {"unused_steps": 1_000_000})
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert lines == ["exp: 100% (2,000,000 / 2,000,000 steps = 2 runs x 1,000,000); best single_phase @ 1: 999"]


def test_a_line_is_written_once_the_interval_has_passed(monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr(progress, "LOG_EVERY_S", 0.0)
    bar = ProgressBar("exp", 1, 4000, stream=log)
    for _ in range(4):
        bar.on_event("evaluation", row(1000, 1.0))
    assert log.getvalue().splitlines()[:2] == [
        "exp: 25% (1,000 / 4,000 steps = 1 run x 4,000); best single_phase @ 1: 1",
        "exp: 50% (2,000 / 4,000 steps = 1 run x 4,000); best single_phase @ 1: 1",
    ]


def test_quiet_writes_nothing():
    log = io.StringIO()
    bar = ProgressBar("exp", 1, 4000, enabled=False, stream=log)
    bar.on_event("evaluation", row(1000, 1.0))
    bar.close()
    assert log.getvalue() == ""


def test_successive_halving_counts_only_its_full_budget_rung():
    log = io.StringIO()
    bar = ProgressBar("exp", 1, 4000, stream=log)
    halving = {"strategy": "successive_halving", "budget_per_design": 0.1, "phase": "retrain"}
    bar.on_event("evaluation", row(1000, 9.0, **halving, rung_budget=0.3))  # a promotion to a lower rung
    bar.on_event("evaluation", row(1000, 5.0, **halving, rung_budget=1.0))  # the top rung
    bar.on_event("evaluation", row(2000, 7.0, strategy="successive_halving", budget_per_design=0.1, rung_budget=0.1))
    bar.close()
    assert log.getvalue().splitlines()[-1].endswith("best successive_halving @ 0.1: 5")


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_terminal_bar_says_its_total_is_runs_times_the_budget_per_run():
    """A spec's total_steps is per run: two runs of 20,000 show 40,000 as 2 runs x 20,000."""
    screen = Terminal()
    bar = ProgressBar("exp", 2, 20_000, stream=screen)
    bar.on_event("evaluation", row(10_000, 1.0))
    bar.close()
    last = screen.getvalue().split("\r")[-1]
    assert last.startswith("exp [2 runs x 20,000 steps]:  25%") and "10.0k/40.0k" in last
