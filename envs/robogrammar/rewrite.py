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

from collections.abc import Iterator
from dataclasses import dataclass, replace

from coopt.envs.robogrammar.dot import DotGraph
from coopt.envs.robogrammar.graph import (
    Edge,
    GrammarError,
    Graph,
    Node,
    NodeAttrs,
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


def find_matches(pattern: Graph, target: Graph) -> Iterator[Match]:
    """Injective label-respecting embeddings of ``pattern`` in ``target``, in RoboGrammar's order.

    Pattern nodes are assigned in order, each to the lowest-numbered target
    node still consistent, backtracking depth first: matches come out in
    lexicographic order of their node mappings.
    """
    mapping: list[int] = []
    labels = [node.attrs.require_label for node in pattern.nodes]
    everywhere = [target.nodes_labelled.get(label, ()) if label else range(len(target.nodes)) for label in labels]
    # pattern edges to check once node i is assigned: those to itself and to nodes assigned before it
    checks = [
        [e for e in pattern.edges if (e.head == i and e.tail <= i) or (e.tail == i and e.head < i)]
        for i in range(len(pattern.nodes))
    ]
    successors, predecessors = target.neighbours

    def candidates(i: int):
        """Target nodes that could take pattern node i, ascending (neighbours of an assigned node if linked)."""
        for edge in checks[i]:
            if edge.tail != i:
                return successors.get(mapping[edge.tail], ())
            if edge.head != i:
                return predecessors.get(mapping[edge.head], ())
        return everywhere[i]

    def consistent(i: int, j: int) -> bool:
        if j in mapping or (labels[i] and target.nodes[j].attrs.label != labels[i]):
            return False
        for edge in checks[i]:
            tail = j if edge.tail == i else mapping[edge.tail]
            head = j if edge.head == i else mapping[edge.head]
            if not _covered(target, tail, head, edge.attrs.require_label):
                return False
        return True

    def extend() -> Iterator[Match]:
        i = len(mapping)
        if i == len(pattern.nodes):
            yield _complete(pattern, target, tuple(mapping))
            return
        for j in candidates(i):
            if consistent(i, j):
                mapping.append(j)
                yield from extend()
                mapping.pop()

    yield from extend()


def _covered(target: Graph, tail: int, head: int, label: str) -> tuple[int, ...]:
    """Target edges from tail to head with the required label (any label if none is required)."""
    edges = target.edges_between.get((tail, head), ())
    return tuple(n for n in edges if target.edges[n].attrs.label == label) if label else edges


def _complete(pattern: Graph, target: Graph, nodes: tuple[int, ...]) -> Match:
    edges = tuple(_covered(target, nodes[e.tail], nodes[e.head], e.attrs.require_label) for e in pattern.edges)
    return Match(nodes, edges)


def is_applicable(rule: Rule, target: Graph, match: Match) -> bool:
    """The dangling-edge condition: no edge outside the match may touch a node the rule removes."""
    removed = set(match.nodes) - {match.nodes[lhs] for lhs, _, _ in rule.common_nodes}
    matched_edges = {n for edges in match.edges for n in edges}
    return not any(
        n not in matched_edges and (e.tail in removed or e.head in removed) for n, e in enumerate(target.edges)
    )


def first_applicable_match(rule: Rule, target: Graph) -> Match | None:
    return next((m for m in find_matches(rule.lhs, target) if is_applicable(rule, target, m)), None)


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
    for lhs, rhs, attrs in rule.common_nodes:
        target_node = match.nodes[lhs]
        node = target.nodes[target_node]
        merged = copy_non_defaults(node.attrs, attrs)
        # A node the rule required by label takes the rule's label, even an empty one.
        merged = replace(merged, label=attrs.label if attrs.require_label else merged.label, require_label="")
        target_to_result[target_node] = rhs_to_result[rhs] = len(nodes)
        nodes.append(Node(node.name, merged))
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
