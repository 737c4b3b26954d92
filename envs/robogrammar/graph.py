"""Robot graphs: nodes are links, edges are joints, as in RoboGrammar.

A node carries the attributes shared by every instance of a link (shape and
size), an edge those unique to one attachment (where and how the child is
jointed to its parent). A node without a shape or an edge without a joint
type is a nonterminal: the graph is a complete robot only when none is left.

Graphs are immutable; rewriting builds new ones, so derivations can share
them. Defaults are RoboGrammar's (``graph.h``); attributes the shipped
grammar never sets and the simulation does not read (joint limits, scale,
control mode, colours) are not modelled, and ``color`` is accepted but ignored
because it only affects rendering.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any, NamedTuple

from coopt.envs.robogrammar.geometry import IDENTITY, Quaternion, Vector, quat_from_axis_angle


class GrammarError(ValueError):
    """A rule file or graph that cannot be used; the message names the attribute or rule."""


@dataclass(frozen=True)
class NodeAttrs:
    label: str = ""
    require_label: str = ""  # only in rule patterns
    shape: str | None = None  # "capsule" for a terminal link
    length: float = 1.0
    radius: float = 0.05
    density: float = 1.0  # mass per unit length, as in RoboGrammar
    friction: float = 0.9

    @cached_property
    def token(self) -> str:
        """A digest of these attributes, made once: graph keys are built from it."""
        return hashlib.sha1(repr(self).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class EdgeAttrs:
    id: str = ""  # ties an LHS edge to an RHS edge: matched edges are kept and rerouted
    label: str = ""
    require_label: str = ""  # only in rule patterns
    joint_type: str | None = None  # "hinge" or "fixed" for a terminal joint
    offset: float = 1.0  # joint position along the parent: 0 = start, 1 = end
    rotation: Quaternion = IDENTITY  # RoboGrammar's joint_rot ("axis_angle")
    axis: Vector = (0.0, 0.0, 1.0)  # hinge axis in the child's frame
    mirror: bool = False  # mirror this subtree across the xy plane

    @cached_property
    def token(self) -> str:
        """A digest of these attributes, made once: graph keys are built from it."""
        return hashlib.sha1(repr(self).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Node:
    name: str
    attrs: NodeAttrs

    @cached_property
    def digest(self) -> int:
        """This node's share of its graph's signature (its name and attributes), made once."""
        return hash((self.name, self.attrs.token))


@dataclass(frozen=True)
class Edge:
    tail: int
    head: int
    attrs: EdgeAttrs


class Signature(NamedTuple):
    """See :attr:`Graph.signature`."""

    nodes: int
    edges: int
    node_digests: int
    edge_digests: int


@dataclass(frozen=True)
class Graph:
    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...] = ()

    @cached_property
    def key(self) -> str:
        """A hash that ignores node and edge order, like RoboGrammar's graph hash.

        Each node is described by its name, attributes and the attributes of
        its incident edges; each edge by its attributes and its end nodes.
        Isomorphic graphs get the same key. (Like upstream's, the key is not
        a full isomorphism test: exotic non-isomorphic graphs with the same
        local structure could share one; the grammar's trees do not.)
        """
        incoming: list[list[str]] = [[] for _ in self.nodes]
        outgoing: list[list[str]] = [[] for _ in self.nodes]
        for edge in self.edges:
            incoming[edge.head].append(edge.attrs.token)
            outgoing[edge.tail].append(edge.attrs.token)
        nodes = [
            (node.name, node.attrs.token, tuple(sorted(incoming[i])), tuple(sorted(outgoing[i])))
            for i, node in enumerate(self.nodes)
        ]
        # an edge's ends by their rank among the distinct node descriptions, as good as the descriptions
        rank = {node: r for r, node in enumerate(sorted(set(nodes)))}
        edges = sorted((rank[nodes[e.tail]], rank[nodes[e.head]], e.attrs.token) for e in self.edges)
        blob = repr((sorted(nodes), edges))
        return hashlib.sha1(blob.encode()).hexdigest()

    @cached_property
    def signature(self) -> Signature:
        """What graphs with equal keys always share, cheap to compute: node and edge counts and the sums of
        their digests (``Node.digest``, the edge attributes' ``hash(token)``, per process). A design search
        compares keys only where signatures agree: most graphs it meets have a signature no tree node has,
        and building one's key costs more than rewriting the graph."""
        return Signature(
            len(self.nodes),
            len(self.edges),
            sum(node.digest for node in self.nodes),
            sum(hash(edge.attrs.token) for edge in self.edges),
        )

    @cached_property
    def memo(self) -> dict[Any, Any]:
        """Results of pure functions of this graph, kept with it (what matching indexes, its first match per
        rule pattern, the rules applicable to it): a graph is immutable, so each is computed once."""
        return {}

    def nonterminals(self) -> list[str]:
        """Names of the nodes and edges still to be rewritten (empty for a complete robot)."""
        names = [node.name for node in self.nodes if node.attrs.shape is None]
        names += [
            f"{self.nodes[e.tail].name}->{self.nodes[e.head].name}" for e in self.edges if e.attrs.joint_type is None
        ]
        return names

    def to_json(self) -> dict[str, Any]:
        """Nodes and edges with their non-default attributes (JSON-able)."""
        return {
            "nodes": [{"name": n.name, **_non_defaults(n.attrs)} for n in self.nodes],
            "edges": [{"tail": e.tail, "head": e.head, **_non_defaults(e.attrs)} for e in self.edges],
        }


def _non_defaults(attrs: NodeAttrs | EdgeAttrs) -> dict[str, Any]:
    default = type(attrs)()
    out: dict[str, Any] = {}
    for f in fields(attrs):
        value = getattr(attrs, f.name)
        if value != getattr(default, f.name):
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def copy_non_defaults(dest: NodeAttrs, src: NodeAttrs) -> NodeAttrs:
    """``dest`` with every attribute of ``src`` that differs from the default (RoboGrammar's copyNondefaultAttributes)."""
    default = NodeAttrs()
    changes = {f.name: getattr(src, f.name) for f in fields(src) if getattr(src, f.name) != getattr(default, f.name)}
    return replace(dest, **changes)


# ---- DOT attribute strings -> typed attributes ------------------------------------

_IGNORED = {"color"}  # rendering only


def node_attrs_from_dot(attrs: dict[str, str], where: str) -> NodeAttrs:
    out = NodeAttrs()
    for key, value in attrs.items():
        if key in ("label", "require_label"):
            out = replace(out, **{key: value})
        elif key == "shape":
            if value != "capsule":
                raise GrammarError(f"{where}: unsupported shape {value!r} (only capsule links are modelled)")
            out = replace(out, shape=value)
        elif key in ("length", "radius", "density", "friction"):
            out = replace(out, **{key: _number(value, key, where)})
        elif key not in _IGNORED:
            raise GrammarError(f"{where}: unknown node attribute {key!r}")
    return out


def edge_attrs_from_dot(attrs: dict[str, str], where: str) -> EdgeAttrs:
    out = EdgeAttrs()
    for key, value in attrs.items():
        if key in ("id", "label", "require_label"):
            out = replace(out, **{key: value})
        elif key == "type":
            if value not in ("hinge", "fixed"):
                raise GrammarError(f"{where}: unsupported joint type {value!r} (hinge or fixed)")
            out = replace(out, joint_type=value)
        elif key == "offset":
            out = replace(out, offset=_number(value, key, where))
        elif key == "axis_angle":
            *axis, angle = _numbers(value, 4, key, where)
            out = replace(out, rotation=quat_from_axis_angle(tuple(axis), angle))
        elif key == "joint_axis":
            out = replace(out, axis=tuple(_numbers(value, 3, key, where)))
        elif key == "mirror":
            if value not in ("true", "false", "yes", "no", "1", "0"):
                raise GrammarError(f"{where}: mirror must be true or false, got {value!r}")
            out = replace(out, mirror=value in ("true", "yes", "1"))
        elif key not in _IGNORED:
            raise GrammarError(f"{where}: unknown edge attribute {key!r}")
    return out


def _number(value: str, key: str, where: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise GrammarError(f"{where}: {key} must be a number, got {value!r}") from None


def _numbers(value: str, count: int, key: str, where: str) -> list[float]:
    parts = value.split()
    if len(parts) != count:
        raise GrammarError(f"{where}: {key} needs {count} numbers, got {value!r}")
    return [_number(p, key, where) for p in parts]
