"""Design searches by the name a spec uses: shipped, ``module:Class``, or a ``coopt.searches`` entry point."""

from __future__ import annotations

from typing import Any

import numpy as np

from coopt.envs.base import Problem
from coopt.envs.plugins import Registry
from coopt.strategies.search.base import Search

SEARCHES: Registry[Search] = Registry(
    kind="search",
    group="coopt.searches",
    base=Search,
    builtins={
        "tournament_ga": "coopt.strategies.search.tournament_ga:TournamentGA",
        "evogym_ga": "coopt.strategies.search.evogym_ga:EvogymGA",
        "mcts": "coopt.strategies.search.mcts:MCTS",
    },
)


def make_search(name: str, problem: Problem, rng: np.random.Generator, params: dict[str, Any]) -> Search:
    """Build the search ``name``; unknown names and bad params raise ValueError."""
    return SEARCHES.build(name, problem, rng, **params)
