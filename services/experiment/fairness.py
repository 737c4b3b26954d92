"""Who gets the next free worker: the one with the fewest tasks in flight, ties in turn.

Used twice, the same way: the dispatcher over experiments, an experiment's
engine over its runs. With alike runs it is round robin (they stay level);
with unlike ones it serves first those that ask few tasks at a time - a run
whose search asks one design at a time (mcts) has at most one in flight, so
its next task goes out as soon as its result is in, instead of waiting for
every other run's turn. Such a run is the grid's longest chain (see
``benchmarks/grid_plan.py``), so this is also what shortens the makespan.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, TypeVar


class InFlight(Protocol):
    @property
    def in_flight(self) -> int: ...


T = TypeVar("T", bound=InFlight)


def fewest_in_flight_first(items: Sequence[T], turn: int) -> list[T]:
    """``items`` by tasks in flight, fewest first; ties in round-robin order starting at ``turn``."""
    n = len(items)
    rotated = [items[(turn + i) % n] for i in range(n)]
    return sorted(rotated, key=lambda item: item.in_flight)  # stable: ties keep the rotation
