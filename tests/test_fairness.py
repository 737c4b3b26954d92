"""Who gets the next free worker: fewest tasks in flight first, ties in turn."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import given
from hypothesis import strategies as st

from coopt.services.experiment.fairness import fewest_in_flight_first


@dataclass
class Item:
    name: str
    in_flight: int


def test_alike_items_come_round_robin():
    items = [Item(n, 0) for n in "abc"]
    assert ["".join(i.name for i in fewest_in_flight_first(items, turn)) for turn in range(4)] == [
        "abc",
        "bca",
        "cab",
        "abc",
    ]


def test_the_one_with_fewest_in_flight_comes_first_whatever_the_turn():
    items = [Item("ga", 40), Item("mcts", 0), Item("other", 3)]
    assert [i.name for i in fewest_in_flight_first(items, turn=0)] == ["mcts", "other", "ga"]


@given(st.lists(st.integers(0, 5), min_size=1, max_size=12), st.integers(0, 100))
def test_an_ordering_of_all_items_by_in_flight(counts, turn):
    items = [Item(str(i), c) for i, c in enumerate(counts)]
    order = fewest_in_flight_first(items, turn)
    assert sorted(i.name for i in order) == sorted(i.name for i in items)
    assert [i.in_flight for i in order] == sorted(counts)
