"""Design searches by the name a spec uses: shipped, ``module:Class``, or a ``coopt.searches`` entry point."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.base import Problem
from envs.plugins import Registry
from strategies.search.base import Search

SEARCHES: Registry[Search] = Registry(
    kind="search",
    group="coopt.searches",
    base=Search,
    builtins={
        "tournament_ga": "strategies.search.tournament_ga:TournamentGA",
        "evogym_ga": "strategies.search.evogym_ga:EvogymGA",
        "mcts": "strategies.search.mcts:MCTS",
    },
)


def make_search(name: str, problem: Problem, rng: np.random.Generator, params: dict[str, Any]) -> Search:
    """Build the search ``name``; unknown names and bad params raise ValueError."""
    cls = SEARCHES.load(name)
    try:
        return cls(problem, rng, **params)
    except TypeError as err:
        raise ValueError(f"search_params: {err}") from None
