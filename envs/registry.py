"""Problems by the name a spec uses, with each problem's default learner and search.

Problems are imported lazily so that naming one never pays for the others'
simulators.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from envs.base import Problem


@dataclass(frozen=True)
class ProblemEntry:
    name: str
    target: str  # "module:Class"
    learner: str
    search: str
    search_params: dict[str, Any] = field(default_factory=dict)

    def load(self) -> type[Problem]:
        module, cls = self.target.split(":")
        return getattr(importlib.import_module(module), cls)


PROBLEMS: dict[str, ProblemEntry] = {
    entry.name: entry
    for entry in [
        ProblemEntry(
            "rem2d",
            "envs.rem2d.problem:Rem2DProblem",
            learner="cmaes",
            search="tournament_ga",
            search_params={"population": 100, "tournament_size": 4},
        ),
        ProblemEntry(
            "evogym",
            "envs.evogym.problem:EvogymProblem",
            learner="ppo",
            search="evogym_ga",
            search_params={"population": 25},
        ),
        ProblemEntry(
            "rem3d",
            "envs.rem3d.problem:Rem3DProblem",
            learner="de",  # the study's code trained with nevergrad's TwoPointsDE (its text says CMA-ES)
            search="tournament_ga",
            search_params={"population": 100, "tournament_size": 2, "crossover_rate": 0.05, "select_initial": False},
        ),
        ProblemEntry(
            "robogrammar",
            "envs.robogrammar.problem:RoboGrammarProblem",
            learner="mppi",
            search="mcts",
        ),
    ]
}


def problem_entry(name: str) -> ProblemEntry:
    if name not in PROBLEMS:
        raise ValueError(f"unknown problem {name!r}; known: {', '.join(sorted(PROBLEMS))}")
    return PROBLEMS[name]


def make_problem(name: str, params: dict[str, Any]) -> Problem:
    """Build problem ``name`` with its constructor params; bad params raise ValueError."""
    cls = problem_entry(name).load()
    try:
        return cls(**params)
    except TypeError as err:
        raise ValueError(f"problem_params: {err}") from None
