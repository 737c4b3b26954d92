"""Monte Carlo tree search over grammar derivations, as in RoboGrammar's design search.

States are partial derivations (keyed by their graph, so rule sequences that
derive the same graph share a node); actions are the applicable rules. One
iteration: descend the tree by UCT while the state is in it, add the first
state that is not, finish the derivation (the rollout), and train the
resulting robot; its fitness is backed up along every node of the path and,
for AMAF, credited to every rule used after each node.

The rollout picks rules as upstream's ``TreeSearch.select_action`` does
(``examples/design_search/mcts.py:39-62``): by UCT at a state that is in the
tree, uniformly at random elsewhere. The state just added is in the tree with
no visits, so the rollout's first rule from it is always its first
applicable rule in grammar order (untried actions score infinity and ties go
to the first); the tree thus widens in grammar order.

UCT scores on the best result, not the mean, blended with AMAF:

    (1 - w) max_a + w amaf_max_a + sqrt(2 ln N / n_a),   w = sqrt(k / (3 N + k)),  k = 10

with untried actions first (in grammar order). A rollout that does not give
a valid robot (incomplete at the depth limit, or self-colliding) is retried
from the same node, for free; a trained robot whose result is rejected
(the problem's penalty fitness, or a result above the problem's
``result_bound`` if it has one: upstream's ``get_result`` returns None for
``result > task.result_bound``) also counts as a failed try. After ``max_tries`` failures the node is blocked: the tree
policy and the rollouts no longer enter it. When every action from the root
is blocked the search is over.

Upstream retries a rejected result at once; here it is told (its training
spent budget) and the next ``ask`` retries, which is the same sequence of
tries.

Asks one design per batch: ``{"rules": [...], "graph": {...}}``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from pydantic import Field

from coopt.envs.base import Design, Problem
from coopt.envs.params import Params
from coopt.strategies.search.base import Search


class Derivation(Protocol):
    @property
    def key(self) -> str:
        """Identifies the derived graph: derivations with equal keys share a tree node."""

    @property
    def signature(self) -> Hashable:
        """Cheaper than the key and equal wherever keys are: a signature no tree node has means the state is
        not in the tree, without building its key."""

    @property
    def complete(self) -> bool:
        """Whether the derivation is a finished robot."""


class GrammarProblem(Protocol):
    """The view of a problem that MCTS searches: derivations by rules (e.g. RoboGrammarProblem)."""

    failure_fitness: float
    result_bound: float  # optional: results above it are rejected (infinite if absent)

    def start(self) -> Derivation: ...
    def applicable_rules(self, derivation: Derivation) -> list[str]: ...
    def step(self, derivation: Derivation, rule: str) -> Derivation: ...
    def signature_after(self, derivation: Derivation, rule: str) -> Hashable:
        """``step(derivation, rule).signature``, cheaper than the step."""

    def design_of(self, derivation: Derivation) -> Design: ...
    def is_valid(self, design: Design) -> bool: ...


@dataclass
class _Node:
    state: Derivation
    visits: int = 0
    blocked: bool = False
    action_visits: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    action_max: dict[str, float] = field(default_factory=lambda: defaultdict(lambda: -math.inf))
    amaf_max: dict[str, float] = field(default_factory=lambda: defaultdict(lambda: -math.inf))
    children: dict[str, Derivation] = field(default_factory=dict)  # rule -> next state, computed once


@dataclass
class _Iteration:
    path: list[Derivation]  # states from the root to the selected node
    actions: list[str]
    leaf: _Node
    tries: int = 0
    asked: tuple[list[Derivation], list[str]] | None = None  # the rollout of the design awaiting its fitness


class MCTSParams(Params):
    """RoboGrammar's MCTS settings; the defaults are the study's."""

    max_tries: int = Field(1000, ge=1, description="failed rollouts from a node before it is blocked")
    amaf_threshold: float = Field(
        10.0,
        gt=0,
        description="k of the AMAF weight: a node's value blends in sqrt(k / (3 visits + k)) of its all-moves-as-first estimate",
    )


class MCTS(Search):
    name = "mcts"
    slow = True  # milliseconds of rollouts per design (benchmarks/mcts.py)

    Params = MCTSParams
    params: MCTSParams

    def __init__(self, problem: Problem, rng: np.random.Generator, **params: Any) -> None:
        super().__init__(problem, rng, **params)
        for method in ("start", "applicable_rules", "step", "signature_after", "design_of"):
            if not callable(getattr(problem, method, None)):
                raise ValueError(f"search mcts needs a grammar problem; {problem.name!r} has no {method}()")
        self.grammar: GrammarProblem = problem  # type: ignore[assignment]
        self.result_bound = float(getattr(problem, "result_bound", math.inf))
        root = self.grammar.start()
        self.root_key = root.key
        self.nodes: dict[str, _Node] = {self.root_key: _Node(root)}
        self.blocked: set[str] = set()
        # the tree's and the blocked nodes' signatures: most states a rollout meets have none of them
        self.signatures: set[Hashable] = {root.signature}
        self.blocked_signatures: set[Hashable] = set()
        self._iteration: _Iteration | None = None

    # -- ask / tell ----------------------------------------------------------------------

    def ask(self, budget_used: float) -> list[Design]:
        while not self.nodes[self.root_key].blocked:
            if self._iteration is None:
                self._iteration = self._select()
            iteration = self._iteration
            while iteration.tries < self.params.max_tries:
                iteration.tries += 1
                states, actions = self._rollout(iteration.path, iteration.actions)
                if states[-1].complete:
                    design = self.grammar.design_of(states[-1])
                    if self.grammar.is_valid(design):
                        iteration.asked = (states, actions)
                        return [design]
            self._block(iteration.leaf)
        return []

    def tell(self, fitnesses: Sequence[float]) -> None:
        iteration = self._iteration
        if iteration is None or iteration.asked is None or len(fitnesses) != 1:
            raise ValueError("mcts: tell exactly one fitness for the design last asked")
        states, actions = iteration.asked
        iteration.asked = None
        result = float(fitnesses[0])
        if not math.isfinite(result) or result <= self.grammar.failure_fitness or result > self.result_bound:
            return  # a failed try: the next ask rolls out from the same node again
        for i, state in enumerate(states[:-1]):
            node = self._node_of(state)
            if node is not None:
                self._update(node, actions[i:], result)
        self._iteration = None

    # -- the four phases -----------------------------------------------------------------

    def _select(self) -> _Iteration:
        """Descend by UCT while in the tree; add the first state outside it (or stop at a leaf)."""
        path, actions = [self.nodes[self.root_key].state], []
        node = self.nodes[self.root_key]
        while True:
            choices = self._available(node.state, node)
            if not choices:
                return _Iteration(path, actions, node)
            action = max(choices, key=lambda a: self._uct(node, a))
            state = self._child(node, action)
            path.append(state)
            actions.append(action)
            child = self._node_of(state)
            if child is None:
                leaf = self.nodes[state.key] = _Node(state)
                self.signatures.add(state.signature)
                return _Iteration(path, actions, leaf)
            node = child

    def _rollout(self, path: list[Derivation], actions: list[str]) -> tuple[list[Derivation], list[str]]:
        """Finish the derivation: UCT at states in the tree, uniformly random rules elsewhere."""
        states, actions = list(path), list(actions)
        while True:
            node = self._node_of(states[-1])
            choices = self._available(states[-1], node)
            if not choices:
                return states, actions
            if node is not None:
                action = max(choices, key=lambda a: self._uct(node, a))
            else:
                action = choices[int(self.rng.integers(len(choices)))]
            states.append(self.grammar.step(states[-1], action))  # this derivation's, not the node's
            actions.append(action)

    def _update(self, node: _Node, actions_after: list[str], result: float) -> None:
        node.visits += 1
        first = actions_after[0]
        node.action_visits[first] += 1
        node.action_max[first] = max(node.action_max[first], result)
        for action in set(actions_after):
            node.amaf_max[action] = max(node.amaf_max[action], result)

    def _block(self, node: _Node) -> None:
        node.blocked = True
        self.blocked.add(node.state.key)
        self.blocked_signatures.add(node.state.signature)
        self._iteration = None

    # -- helpers -------------------------------------------------------------------------

    def _uct(self, node: _Node, action: str) -> float:
        visits = node.action_visits[action]
        if visits == 0:
            return math.inf
        w = math.sqrt(self.params.amaf_threshold / (3 * node.visits + self.params.amaf_threshold))
        value = (1.0 - w) * node.action_max[action] + w * node.amaf_max[action]
        return value + math.sqrt(2.0 * math.log(node.visits) / visits)

    def _node_of(self, state: Derivation) -> _Node | None:
        """The tree's node for ``state``, if it has one (the key is built only if a tree node has its signature)."""
        return self.nodes.get(state.key) if state.signature in self.signatures else None

    def _available(self, state: Derivation, node: _Node | None = None) -> list[str]:
        """Applicable rules whose next state is not blocked (the next state is built only if a blocked node
        has its signature; a tree node keeps its children)."""
        choices = self.grammar.applicable_rules(state)
        if not self.blocked:
            return choices
        if node is not None:
            return [a for a in choices if not self._is_blocked(self._child(node, a))]
        return [
            a
            for a in choices
            if self.grammar.signature_after(state, a) not in self.blocked_signatures
            or self.grammar.step(state, a).key not in self.blocked
        ]

    def _is_blocked(self, state: Derivation) -> bool:
        return state.signature in self.blocked_signatures and state.key in self.blocked

    def _child(self, node: _Node, action: str) -> Derivation:
        if action not in node.children:
            node.children[action] = self.grammar.step(node.state, action)
        return node.children[action]
