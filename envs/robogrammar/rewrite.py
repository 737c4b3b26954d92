"""Graph rewriting with RoboGrammar's rules: matching, the dangling-edge check, application.

A rule is one DOT graph with subgraphs ``L`` (the pattern) and ``R`` (the
replacement). Nodes in both are kept ("common") and get the RHS attributes;
LHS-only nodes are removed, RHS-only nodes added. LHS edges are removed
unless an RHS edge has the same ``id``, in which case every matched target
edge is kept with its attributes and rerouted to the RHS edge's ends.

Everything here mirrors ``graph_rewrite.cpp`` closely, including the order in
which matches are found and in which the result's nodes and edges are laid
out, because "apply the rule at its first match" makes a rule sequence mean
one particular robot only if that order is reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache, cached_property
from typing import Any

from coopt.envs.robogrammar.dot import DotGraph
from coopt.envs.robogrammar.graph import (
    Edge,
    GrammarError,
    Graph,
    Node,
    NodeAttrs,
    Signature,
    copy_non_defaults,
    edge_attrs_from_dot,
    node_attrs_from_dot,
)


@dataclass(frozen=True)
class Rule:
    name: str
    lhs: Graph
    rhs: Graph
    common_nodes: tuple[tuple[int, int, NodeAttrs], ...]  # (lhs index, rhs index, attributes of the rule's node)
    common_edges: tuple[tuple[int, int], ...]  # (lhs edge, rhs edge) sharing an id

    @cached_property
    def pattern(self) -> Pattern:
        kept = {lhs for lhs, _, _ in self.common_nodes}
        return compile_pattern(self.lhs, tuple(i for i in range(len(self.lhs.nodes)) if i not in kept))

    @cached_property
    def kept_nodes(self) -> dict[tuple[int, str, str], Node]:
        """(common node, a target node's name and attributes' token) -> what it becomes: see :func:`_kept`."""
        return {}

    @cached_property
    def added(self) -> Signature:
        """The signature of what the rule adds to every graph it rewrites: its RHS-only nodes and edges."""
        common_nodes = {rhs for _, rhs, _ in self.common_nodes}
        common_edges = {rhs for _, rhs in self.common_edges}
        nodes = [node for i, node in enumerate(self.rhs.nodes) if i not in common_nodes]
        edges = [edge for m, edge in enumerate(self.rhs.edges) if m not in common_edges]
        return Signature(
            len(nodes),
            len(edges),
            sum(node.digest for node in nodes),
            sum(hash(edge.attrs.token) for edge in edges),
        )


@dataclass(frozen=True)
class Match:
    nodes: tuple[int, ...]  # pattern node i -> target node nodes[i]
    edges: tuple[tuple[int, ...], ...]  # pattern edge m -> all target edges it covers


def rule_from_dot(graph: DotGraph) -> Rule:
    """The rule a DOT graph describes; the ``L`` and ``R`` subgraphs are required."""
    where = f"rule {graph.name!r}"
    if "L" not in graph.subgraphs or "R" not in graph.subgraphs:
        raise GrammarError(f'{where}: needs subgraphs named "L" and "R"')
    left, right = graph.subgraphs["L"], graph.subgraphs["R"]
    attrs = {name: node_attrs_from_dot(graph.node_attrs[name], f"{where}, node {name!r}") for name in graph.nodes}
    lhs_index: dict[str, int] = {}
    rhs_index: dict[str, int] = {}
    lhs_nodes: list[Node] = []
    rhs_nodes: list[Node] = []
    common: list[tuple[int, int, NodeAttrs]] = []
    for name in graph.nodes:
        in_l, in_r = name in left.nodes, name in right.nodes
        if not (in_l or in_r):
            raise GrammarError(f"{where}: node {name!r} is in neither L nor R")
        if in_l:
            lhs_index[name] = len(lhs_nodes)
            lhs_nodes.append(Node(name, attrs[name]))
        if in_r:
            rhs_index[name] = len(rhs_nodes)
            rhs_nodes.append(Node(name, attrs[name]))
        if in_l and in_r:
            common.append((lhs_index[name], rhs_index[name], attrs[name]))
    lhs_edges: list[Edge] = []
    rhs_edges: list[Edge] = []
    lhs_ids: dict[str, int] = {}
    rhs_ids: dict[str, int] = {}
    for m, dot_edge in enumerate(graph.edges):
        edge_attrs = edge_attrs_from_dot(dot_edge.attrs, f"{where}, line {dot_edge.line}")
        in_l, in_r = m in left.edges, m in right.edges
        if in_l == in_r:
            raise GrammarError(f"{where}, line {dot_edge.line}: an edge must be in exactly one of L and R")
        side, index, edges, ids = ("L", lhs_index, lhs_edges, lhs_ids) if in_l else ("R", rhs_index, rhs_edges, rhs_ids)
        if edge_attrs.id:
            if edge_attrs.id in ids:
                raise GrammarError(f"{where}: edge id {edge_attrs.id!r} is used more than once in {side}")
            ids[edge_attrs.id] = len(edges)
        edges.append(Edge(index[dot_edge.tail], index[dot_edge.head], edge_attrs))
    common_edges = tuple((lhs_ids[i], rhs_ids[i]) for i in lhs_ids if i in rhs_ids)
    if not lhs_nodes:
        raise GrammarError(f"{where}: L must have at least one node")
    return Rule(
        graph.name,
        Graph(tuple(lhs_nodes), tuple(lhs_edges)),
        Graph(tuple(rhs_nodes), tuple(rhs_edges)),
        tuple(common),
        common_edges,
    )


class Pattern:
    """A rule's left-hand side compiled once for matching, with the nodes of it the rule removes.

    Matching is what a design search spends its time on (every state of every
    rollout lists its applicable rules), so what depends on the pattern alone
    is worked out here once, and each target graph remembers its first
    applicable match per pattern (in ``Graph.memo``): a graph is matched
    against a pattern at most once, however often it is asked (a tree node's
    state on every descent, a step after the applicable rules were listed).
    Only the pattern's required labels matter, so rules with the same ones and
    the same removed nodes share a Pattern (:func:`compile_pattern`): the
    shipped grammar's four body-joint rules, its six limb-joint rules and its
    two body rules are matched once each.
    """

    def __init__(
        self, labels: tuple[str, ...], edges: tuple[tuple[int, int, str], ...], removed: tuple[int, ...]
    ) -> None:
        self.labels, self.edges, self.removed = labels, edges, removed
        self.node_labels = {label for label in labels if label}
        self.edge_labels = {label for _, _, label in edges if label}
        # pattern edges to check once node i is assigned: those to itself and to nodes assigned before it
        self.checks = tuple(
            tuple((t, h, label) for t, h, label in edges if (h == i and t <= i) or (t == i and h < i))
            for i in range(len(labels))
        )
        # where node i's candidates come from (each ascending, a superset of the nodes that can take it):
        # the successors or predecessors of a node assigned before it, else the nodes with its label, else
        # the tails or heads of the target's edges with the label a pattern edge at i requires, else all
        self.sources: list[tuple[str, Any]] = []
        for i, label in enumerate(labels):
            linked = [
                ("successors", t) if t != i else ("predecessors", h) for t, h, _ in self.checks[i] if (t, h) != (i, i)
            ]
            ends = [
                ("tails" if t == i else "heads", edge_label) for t, h, edge_label in edges if edge_label and i in (t, h)
            ]
            self.sources.append(
                linked[0] if linked else ("labelled", label) if label else ends[0] if ends else ("all", None)
            )

    def first_applicable(self, target: Graph) -> Match | None:
        """The first match the rule can be applied at (None if there is none), remembered by ``target``."""
        memo = target.memo
        if self not in memo:
            index = _index(target)
            if self.node_labels <= index.labelled.keys() and self.edge_labels <= index.labelled_edges.keys():
                memo[self] = self._extend(target, index, [], self.is_applicable)
            else:
                memo[self] = None  # a required label is nowhere in the target
        return memo[self]

    def matches(self, target: Graph) -> list[Match]:
        """Every injective label-respecting embedding in ``target``, in RoboGrammar's order."""
        found: list[Match] = []
        self._extend(target, _index(target), [], lambda _, match: found.append(match) is not None)
        return found

    def is_applicable(self, target: Graph, match: Match) -> bool:
        """The dangling-edge condition: no edge outside the match may touch a node the rule removes."""
        if not self.removed:
            return True
        index = _index(target)
        matched_edges = {n for edges in match.edges for n in edges}
        return not any(
            n not in matched_edges
            for i in self.removed
            for n in (*index.out_edges[match.nodes[i]], *index.in_edges[match.nodes[i]])
        )

    def _extend(self, target: Graph, index: _Index, mapping: list[int], accept) -> Match | None:
        """The first match extending ``mapping`` that ``accept(target, match)`` takes, None if none does.

        Pattern nodes are assigned in order, each to the lowest-numbered target
        node still consistent, backtracking depth first: matches come in
        lexicographic order of their node mappings.
        """
        i = len(mapping)
        if i == len(self.labels):
            match = Match(
                tuple(mapping), tuple(index.covered(mapping[t], mapping[h], label) for t, h, label in self.edges)
            )
            return match if accept(target, match) else None
        source, key = self.sources[i]
        label, checks, node_label = self.labels[i], self.checks[i], index.node_label
        for j in index.candidates(source, mapping[key] if source in ("successors", "predecessors") else key):
            if j in mapping or (label and node_label[j] != label):
                continue
            for t, h, edge_label in checks:
                if not index.linked(j if t == i else mapping[t], j if h == i else mapping[h], edge_label):
                    break
            else:
                mapping.append(j)
                found = self._extend(target, index, mapping, accept)
                mapping.pop()
                if found is not None:
                    return found
        return None


class _Index:
    """What matching looks up in a target graph: one pass over it, the rest on demand; kept in its memo."""

    def __init__(self, graph: Graph) -> None:
        self.nodes = graph.nodes
        self.node_label = [node.attrs.label for node in graph.nodes]
        self.labelled: dict[str, list[int]] = {}  # nodes carrying each label, ascending
        for i, label in enumerate(self.node_label):
            self.labelled.setdefault(label, []).append(i)
        self.tails = [e.tail for e in graph.edges]
        self.heads = [e.head for e in graph.edges]
        self.edge_labels = [e.attrs.label for e in graph.edges]
        self.out_edges: list[list[int]] = [[] for _ in graph.nodes]  # in edge order
        self.in_edges: list[list[int]] = [[] for _ in graph.nodes]
        self.labelled_edges: dict[str, list[int]] = {}
        for n, edge in enumerate(graph.edges):
            self.out_edges[edge.tail].append(n)
            self.in_edges[edge.head].append(n)
            self.labelled_edges.setdefault(self.edge_labels[n], []).append(n)
        self._sorted: dict[Any, list[int]] = {}

    def candidates(self, source: str, key: Any) -> Any:
        """Target nodes by one of Pattern.sources, ascending without repeats."""
        if source == "labelled":
            return self.labelled.get(key, ())
        if source == "all":
            return range(len(self.nodes))
        if (source, key) not in self._sorted:
            if source == "successors":
                found = {self.heads[n] for n in self.out_edges[key]}
            elif source == "predecessors":
                found = {self.tails[n] for n in self.in_edges[key]}
            else:
                ends = self.tails if source == "tails" else self.heads
                found = {ends[n] for n in self.labelled_edges.get(key, ())}
            self._sorted[source, key] = sorted(found)
        return self._sorted[source, key]

    def linked(self, tail: int, head: int, label: str) -> bool:
        """Whether an edge goes from tail to head (with the required label, if any)."""
        heads, labels = self.heads, self.edge_labels
        for n in self.out_edges[tail]:
            if heads[n] == head and (not label or labels[n] == label):
                return True
        return False

    def covered(self, tail: int, head: int, label: str) -> tuple[int, ...]:
        """Target edges from tail to head (with the required label, if any), in edge order."""
        heads, labels = self.heads, self.edge_labels
        return tuple(n for n in self.out_edges[tail] if heads[n] == head and (not label or labels[n] == label))


def _index(graph: Graph) -> _Index:
    memo = graph.memo
    if _Index not in memo:
        memo[_Index] = _Index(graph)
    return memo[_Index]


def compile_pattern(lhs: Graph, removed: tuple[int, ...] = ()) -> Pattern:
    """The Pattern of ``lhs`` (only its nodes' and edges' required labels matter), one per distinct pattern."""
    labels = tuple(node.attrs.require_label for node in lhs.nodes)
    edges = tuple((e.tail, e.head, e.attrs.require_label) for e in lhs.edges)
    return _pattern(labels, edges, removed)


@cache
def _pattern(labels: tuple[str, ...], edges: tuple[tuple[int, int, str], ...], removed: tuple[int, ...]) -> Pattern:
    return Pattern(labels, edges, removed)


def find_matches(pattern: Graph, target: Graph) -> list[Match]:
    """Injective label-respecting embeddings of ``pattern`` in ``target``, in RoboGrammar's order."""
    return compile_pattern(pattern).matches(target)


def first_applicable_match(rule: Rule, target: Graph) -> Match | None:
    return rule.pattern.first_applicable(target)


@cache
def _merged(node: NodeAttrs, rule: NodeAttrs) -> NodeAttrs:
    """A kept node's attributes after the rewrite (one object per distinct result, so its text is made once)."""
    merged = copy_non_defaults(node, rule)
    # A node the rule required by label takes the rule's label, even an empty one.
    return replace(merged, label=rule.label if rule.require_label else merged.label, require_label="")


def _kept(rule: Rule, common: int, node: Node) -> Node:
    """What target ``node`` becomes as the rule's common node ``common``: one object per distinct node (a
    grammar derives few), so its digest is made once and each rewrite of the node builds nothing."""
    key = (common, node.name, node.attrs.token)
    kept = rule.kept_nodes.get(key)
    if kept is None:
        kept = rule.kept_nodes[key] = Node(node.name, _merged(node.attrs, rule.common_nodes[common][2]))
    return kept


def signature_after(rule: Rule, target: Graph, match: Match) -> Signature:
    """``apply_rule(rule, target, match).signature`` without building the graph: the target's, less the
    matched nodes and edges, plus the kept nodes' merged attributes, the rerouted edges and what the rule adds.
    A design search asks it of every rule it might take, to tell which lead to a state it knows."""
    nodes, edges, node_digests, edge_digests = target.signature
    for i in match.nodes:
        node_digests -= target.nodes[i].digest
    for common, (lhs, _, _) in enumerate(rule.common_nodes):
        node_digests += _kept(rule, common, target.nodes[match.nodes[lhs]]).digest
    matched_edges = {n for covered in match.edges for n in covered}
    edges -= len(matched_edges)
    for n in matched_edges:
        edge_digests -= hash(target.edges[n].attrs.token)
    for lhs_edge, _ in rule.common_edges:
        edges += len(match.edges[lhs_edge])
        for n in match.edges[lhs_edge]:
            edge_digests += hash(target.edges[n].attrs.token)
    added = rule.added
    return Signature(
        nodes - len(match.nodes) + len(rule.common_nodes) + added.nodes,
        edges + added.edges,
        node_digests + added.node_digests,
        edge_digests + added.edge_digests,
    )


def apply_rule(rule: Rule, target: Graph, match: Match) -> Graph:
    """The rewritten graph; node and edge order as in RoboGrammar's applyRule."""
    nodes: list[Node] = []
    target_to_result: dict[int, int] = {}
    rhs_to_result: dict[int, int] = {}
    in_lhs = set(match.nodes)
    for i, node in enumerate(target.nodes):
        if i not in in_lhs:
            target_to_result[i] = len(nodes)
            nodes.append(node)
    for common, (lhs, rhs, _) in enumerate(rule.common_nodes):
        target_node = match.nodes[lhs]
        target_to_result[target_node] = rhs_to_result[rhs] = len(nodes)
        nodes.append(_kept(rule, common, target.nodes[target_node]))
    common_rhs = {rhs for _, rhs, _ in rule.common_nodes}
    for i, node in enumerate(rule.rhs.nodes):
        if i not in common_rhs:
            rhs_to_result[i] = len(nodes)
            nodes.append(node)
    edges: list[Edge] = []
    matched_edges = {n for covered in match.edges for n in covered}
    for n, edge in enumerate(target.edges):
        if n not in matched_edges:
            if edge.tail not in target_to_result or edge.head not in target_to_result:
                raise GrammarError(f"rule {rule.name!r}: the result would have a dangling edge")
            edges.append(Edge(target_to_result[edge.tail], target_to_result[edge.head], edge.attrs))
    for lhs_edge, rhs_edge in rule.common_edges:
        rerouted = rule.rhs.edges[rhs_edge]
        for n in match.edges[lhs_edge]:
            edges.append(Edge(rhs_to_result[rerouted.tail], rhs_to_result[rerouted.head], target.edges[n].attrs))
    common_rhs_edges = {rhs for _, rhs in rule.common_edges}
    for m, edge in enumerate(rule.rhs.edges):
        if m not in common_rhs_edges:
            edges.append(Edge(rhs_to_result[edge.tail], rhs_to_result[edge.head], edge.attrs))
    return Graph(tuple(nodes), tuple(edges))
