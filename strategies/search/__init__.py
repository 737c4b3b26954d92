"""Design searches, by the name a spec uses for them."""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.base import Problem
from strategies.search.base import Search
from strategies.search.evogym_ga import EvogymGA
from strategies.search.mcts import MCTS
from strategies.search.tournament_ga import TournamentGA

SEARCHES: dict[str, type[Search]] = {TournamentGA.name: TournamentGA, EvogymGA.name: EvogymGA, MCTS.name: MCTS}


def make_search(name: str, problem: Problem, rng: np.random.Generator, params: dict[str, Any]) -> Search:
    """Build the search ``name``; unknown names and bad params raise ValueError."""
    if name not in SEARCHES:
        raise ValueError(f"unknown search {name!r}; known: {', '.join(sorted(SEARCHES))}")
    try:
        return SEARCHES[name](problem, rng, **params)
    except TypeError as err:
        raise ValueError(f"search_params: {err}") from None
