"""A RoboGrammar grammar: its rules, the start graph, and derivations by rule sequences.

Derivation starts from one node labelled ``robot`` and applies each rule of a
sequence at its first applicable match, so a rule sequence alone determines
the robot. The shipped grammar is ``grammar_apr30.dot`` from RoboGrammar
(MIT licence, ``LICENSE.RoboGrammar.txt`` beside it), the one the study used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources

from coopt.envs.robogrammar.dot import parse_dot
from coopt.envs.robogrammar.graph import GrammarError, Graph, Node, NodeAttrs, Signature
from coopt.envs.robogrammar.rewrite import (
    Match,
    Rule,
    apply_rule,
    first_applicable_match,
    rule_from_dot,
    signature_after,
)

GRAMMAR_FILE = "grammar_apr30.dot"


class DerivationError(ValueError):
    """A rule sequence that does not derive a graph; the message names the rule and its position."""


@dataclass(frozen=True)
class Derivation:
    """A rule sequence and the graph it derives."""

    rules: tuple[str, ...]
    graph: Graph

    @property
    def complete(self) -> bool:
        return not self.graph.nonterminals()

    @property
    def key(self) -> str:
        """The derived graph's order-independent hash (sequences giving the same graph share it)."""
        return self.graph.key

    @property
    def signature(self) -> Signature:
        """What derivations with equal keys share, far cheaper than the key (:attr:`Graph.signature`)."""
        return self.graph.signature


class Grammar:
    def __init__(self, rules: Sequence[Rule]) -> None:
        self.rules = {rule.name: rule for rule in rules}
        if len(self.rules) != len(rules):
            raise GrammarError("rule names must be unique")
        self._patterns = list(dict.fromkeys(rule.pattern for rule in rules))  # each distinct one once

    @classmethod
    def from_dot(cls, text: str) -> Grammar:
        return cls([rule_from_dot(graph) for graph in parse_dot(text)])

    @property
    def rule_names(self) -> list[str]:
        return list(self.rules)

    def start(self) -> Derivation:
        return Derivation((), Graph((Node("robot", NodeAttrs(label="robot")),)))

    def applicable(self, graph: Graph) -> list[str]:
        """Names of the rules with at least one applicable match in ``graph``, in file order (remembered by
        ``graph``, as each rule's first match is: listing them again, or stepping by one, matches nothing)."""
        if self not in graph.memo:
            matched = {pattern: pattern.first_applicable(graph) is not None for pattern in self._patterns}
            graph.memo[self] = tuple(name for name, rule in self.rules.items() if matched[rule.pattern])
        return list(graph.memo[self])

    def step(self, derivation: Derivation, name: str) -> Derivation:
        """Apply rule ``name`` at its first applicable match."""
        rule, match = self._first_match(derivation, name)
        return Derivation((*derivation.rules, name), apply_rule(rule, derivation.graph, match))

    def signature_after(self, derivation: Derivation, name: str) -> Signature:
        """``step(derivation, name).signature``, without rewriting the graph."""
        rule, match = self._first_match(derivation, name)
        return signature_after(rule, derivation.graph, match)

    def _first_match(self, derivation: Derivation, name: str) -> tuple[Rule, Match]:
        if name not in self.rules:
            raise DerivationError(
                f"unknown rule {name!r} at position {len(derivation.rules)}; known rules: {', '.join(self.rules)}"
            )
        rule = self.rules[name]
        match = first_applicable_match(rule, derivation.graph)
        if match is None:
            raise DerivationError(
                f"rule {name!r} at position {len(derivation.rules)} has no applicable match "
                f"in the graph derived by the rules before it"
            )
        return rule, match

    def derive(self, names: Sequence[str]) -> Derivation:
        derivation = self.start()
        for name in names:
            derivation = self.step(derivation, name)
        return derivation


@cache
def shipped_grammar() -> Grammar:
    """The grammar the study used, loaded once per process from the package data."""
    return Grammar.from_dot(resources.files("coopt.envs.robogrammar").joinpath(GRAMMAR_FILE).read_text())
