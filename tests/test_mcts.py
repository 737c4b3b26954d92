"""MCTS over RoboGrammar derivations: valid designs one at a time, learning, retries, blocking."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.strategies.search import make_search
from coopt.strategies.search.mcts import MCTS
from tests.fakes import VectorProblem


@pytest.fixture(scope="module")
def problem() -> RoboGrammarProblem:
    return RoboGrammarProblem()


def dof(problem, design) -> float:
    return float(problem.complexity(design).value)


def run(search, problem, iterations):
    designs = []
    for _ in range(iterations):
        batch = search.ask(0.0)
        assert len(batch) == 1
        designs.append(batch[0])
        search.tell([dof(problem, batch[0])])
    return designs


def test_asks_valid_designs_one_at_a_time_and_learns_from_their_results(problem):
    designs = run(MCTS(problem, np.random.default_rng(0)), problem, 60)
    for design in designs:
        problem.validate(design)
        assert len(design["rules"]) <= problem.params.max_rules
    scores = [dof(problem, d) for d in designs]
    # rewarded for degrees of freedom, the search moves towards robots with more of them
    assert np.mean(scores[40:]) > np.mean(scores[:20]) + 1.5


def test_rollouts_follow_the_tree_policy_inside_the_tree_as_upstream(problem):
    # upstream examples/design_search/mcts.py:39-62 (select_action: UCT when the state has a node,
    # random.choice otherwise) and :104-113 (the rollout starts at the node just added, so its first
    # rule is that node's first applicable rule: untried actions score inf, max keeps the first)
    start = problem.start()
    first = problem.step(start, problem.applicable_rules(start)[0])
    choices = problem.applicable_rules(first)
    for seed in range(4):
        search = MCTS(problem, np.random.default_rng(seed))
        one, two = run(search, problem, 2)
        # iteration 1 adds `first`; its rollout takes first's first rule
        assert one["rules"][:2] == ["make_robot", choices[0]]
        # iteration 2 descends to `first` and takes its next untried rule, adding that state;
        # the rollout's first rule from there is again the first applicable one
        second = problem.step(first, choices[1])
        assert two["rules"][:3] == ["make_robot", choices[1], problem.applicable_rules(second)[0]]


def test_same_seed_same_designs(problem):
    first = run(MCTS(problem, np.random.default_rng(7)), problem, 8)
    assert first == run(MCTS(problem, np.random.default_rng(7)), problem, 8)
    assert first != run(MCTS(problem, np.random.default_rng(8)), problem, 8)


def test_a_rejected_result_is_retried_from_the_same_node_without_backing_it_up(problem):
    search = MCTS(problem, np.random.default_rng(1))
    run(search, problem, 5)
    root = search.nodes[search.root_key]
    visits, size = root.visits, len(search.nodes)
    search.ask(0.0)
    assert len(search.nodes) == size + 1  # a new node for this iteration
    search.tell([problem.failure_fitness])
    assert root.visits == visits  # nothing backed up
    search.ask(0.0)
    assert len(search.nodes) == size + 1  # the same iteration tries again: no new selection
    search.tell([1.0])
    assert root.visits == visits + 1


def test_a_result_above_the_problems_bound_is_a_failed_try():
    # upstream design_search.py@94245f4:290: get_result returns None for result > task.result_bound,
    # and mcts.py's rollout loop then tries again without backing anything up
    bounded = RoboGrammarProblem(result_bound=3.0)
    search = MCTS(bounded, np.random.default_rng(0))
    root = search.nodes[search.root_key]
    search.ask(0.0)
    search.tell([3.5])
    assert root.visits == 0
    search.ask(0.0)
    search.tell([3.0])
    assert root.visits == 1


def test_dead_ends_are_blocked_until_nothing_is_left():
    # The smallest robot takes MIN_RULES = 4 rules, so a spec may not ask for 3; here the search alone
    # is under test, on a depth where every path is a dead end (the params copied past their check).
    cramped = RoboGrammarProblem()
    cramped.params = cramped.params.model_copy(update={"max_rules": 3})
    search = MCTS(cramped, np.random.default_rng(0), max_tries=5)
    assert search.ask(0.0) == []
    assert search.nodes[search.root_key].blocked and len(search.blocked) == 2


def test_needs_a_grammar_problem_checked_params_and_matching_tells(problem):
    with pytest.raises(ValueError, match="grammar problem"):
        MCTS(VectorProblem(), np.random.default_rng(0))
    with pytest.raises(ValueError, match="^search_params.max_tries: Input should be greater than or equal to 1$"):
        make_search("mcts", problem, np.random.default_rng(0), {"max_tries": 0})
    with pytest.raises(ValueError, match="search_params"):
        make_search("mcts", problem, np.random.default_rng(0), {"depth": 40})
    search = MCTS(problem, np.random.default_rng(0))
    with pytest.raises(ValueError, match="exactly one fitness"):
        search.tell([1.0])
    search.ask(0.0)
    with pytest.raises(ValueError, match="exactly one fitness"):
        search.tell([1.0, 2.0])


# ---- the designs of seeded runs, pinned ------------------------------------------------
# Recorded before the matching was cached (2026-12-22): any change to what MCTS asks, in
# which order, or to what it does with a told result changes these digests. Each told
# result is a fixed function of the ask's index and the design, with failed tries (the
# penalty fitness, a result above the bound) mixed in, so retries are pinned too; in the
# cramped problems (few rules, few tries) many nodes are blocked.


def told(index: int, rules: list[str]) -> float:
    if index % 11 == 5:
        return -10.0  # the penalty fitness: a failed try
    if index % 17 == 8:
        return 12.0  # above the result bound: a failed try
    return sum(rule.endswith("_joint") for rule in rules) + 0.01 * len(rules)


def history(problem, seed, asks, **params) -> tuple[list, int, int]:
    """The (rules, told result) of each design asked, the tree's size and its blocked nodes."""
    search = MCTS(problem, np.random.default_rng(seed), **params)
    designs = []
    for index in range(asks):
        batch = search.ask(0.0)
        if not batch:
            break
        result = told(index, batch[0]["rules"])
        designs.append((batch[0]["rules"], result))
        search.tell([result])
    return designs, len(search.nodes), len(search.blocked)


@pytest.mark.parametrize(
    ("problem_params", "seed", "search_params", "pinned"),
    [
        ({}, 0, {}, (60, 52, 0, "322a6f047ccecc9f")),
        ({}, 1, {}, (60, 48, 0, "eaa40e937671a34b")),
        ({}, 2, {}, (60, 50, 0, "406cdcd726c5cc13")),
        ({"max_rules": 8}, 0, {"max_tries": 3}, (200, 61, 40, "bc6bd7e32f706d2a")),
        ({"max_rules": 10}, 1, {"max_tries": 5}, (200, 153, 76, "ff57988d16611ce0")),
    ],
)
def test_seeded_runs_ask_the_designs_pinned_before_the_matching_was_cached(problem_params, seed, search_params, pinned):
    designs, nodes, blocked = history(
        RoboGrammarProblem(**problem_params), seed, 200 if problem_params else 60, **search_params
    )
    digest = hashlib.sha256(json.dumps(designs).encode()).hexdigest()[:16]
    assert (len(designs), nodes, blocked, digest) == pinned
