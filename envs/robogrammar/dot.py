"""A parser for the subset of Graphviz DOT that RoboGrammar's rule files use.

A rule file is a sequence of ``digraph NAME { ... }`` blocks holding node
statements (``a [k=v, ...]``), edge statements (``a -> b -> c [k=v]``) and
named subgraphs (``subgraph L { ... }``). The semantics follow RoboGrammar's
own DOT loader, which the derivations depend on:

- nodes are numbered in order of first mention; a later statement about the
  same node adds to (and overrides) its attributes;
- every node or edge statement makes its nodes and edges members of all
  enclosing subgraphs, so an edge in ``R`` makes both its ends part of ``R``;
- every edge statement creates new edges, even between the same nodes.

Attribute values stay strings here; :mod:`.graph` gives them types. Anything
outside this subset (default attribute statements, undirected edges, ports)
is rejected with the line number, rather than half-understood.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field


class DotError(ValueError):
    """Malformed or unsupported DOT text; the message gives the line."""


@dataclass
class DotEdge:
    tail: str
    head: str
    attrs: dict[str, str]
    line: int


@dataclass
class DotSubgraph:
    nodes: set[str] = field(default_factory=set)
    edges: set[int] = field(default_factory=set)


@dataclass
class DotGraph:
    name: str
    nodes: list[str] = field(default_factory=list)  # in order of first mention
    node_attrs: dict[str, dict[str, str]] = field(default_factory=dict)
    edges: list[DotEdge] = field(default_factory=list)
    subgraphs: dict[str, DotSubgraph] = field(default_factory=dict)


_TOKEN = re.compile(
    r"""
    (?P<space>[ \t\r]+|\n)
  | (?P<comment>//[^\n]*|\#[^\n]*|/\*.*?\*/)
  | (?P<arrow>->)
  | (?P<undirected>--)
  | (?P<punct>[{}\[\];,=:])
  | (?P<string>"(?:[^"\\]|\\.)*")
  | (?P<number>-?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?))
  | (?P<ident>[A-Za-z_\x80-\uffff][A-Za-z0-9_\x80-\uffff]*)
    """,
    re.VERBOSE | re.DOTALL,
)

_KEYWORDS = {"digraph", "graph", "subgraph", "node", "edge", "strict"}


@dataclass(frozen=True)
class _Token:
    kind: str  # "id", "keyword", "->", or the punctuation character
    text: str
    line: int


def _tokens(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    line, pos = 1, 0
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if match is None:
            raise DotError(f"line {line}: unexpected character {text[pos]!r}")
        kind, value = match.lastgroup, match.group()
        if kind == "string":
            tokens.append(_Token("id", re.sub(r'\\(["\\])', r"\1", value[1:-1]), line))
        elif kind in ("number", "ident"):
            lowered = value.lower()
            tokens.append(_Token("keyword", lowered, line) if lowered in _KEYWORDS else _Token("id", value, line))
        elif kind == "arrow":
            tokens.append(_Token("->", value, line))
        elif kind == "undirected":
            raise DotError(f"line {line}: undirected edges ('--') are not supported; rules are digraphs")
        elif kind == "punct":
            tokens.append(_Token(value, value, line))
        line += value.count("\n")
        pos = match.end()
    return tokens


class _Parser:
    def __init__(self, text: str) -> None:
        self.tokens = _tokens(text)
        self.pos = 0

    def peek(self) -> _Token | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def take(self, kind: str | None = None, text: str | None = None) -> _Token:
        token = self.peek()
        if token is None:
            raise DotError("unexpected end of file")
        if (kind is not None and token.kind != kind) or (text is not None and token.text != text):
            wanted = text or kind
            raise DotError(f"line {token.line}: expected {wanted!r}, found {token.text!r}")
        self.pos += 1
        return token

    def accept(self, kind: str) -> bool:
        token = self.peek()
        if token is not None and token.kind == kind:
            self.pos += 1
            return True
        return False

    def graphs(self) -> list[DotGraph]:
        graphs = []
        while self.peek() is not None:
            graphs.append(self.graph())
        return graphs

    def graph(self) -> DotGraph:
        start = self.take("keyword")
        if start.text == "strict":
            start = self.take("keyword")
        if start.text != "digraph":
            raise DotError(f"line {start.line}: expected 'digraph', found {start.text!r}")
        name = self.take("id").text if self.peek() is not None and self.peek().kind == "id" else ""
        graph = DotGraph(name)
        self.take("{")
        self.statements(graph, [])
        self.take("}")
        return graph

    def statements(self, graph: DotGraph, enclosing: list[DotSubgraph]) -> None:
        while (token := self.peek()) is not None and token.kind != "}":
            if token.kind == "keyword" and token.text == "subgraph":
                self.take()
                name = self.take("id").text if self.peek() is not None and self.peek().kind == "id" else ""
                subgraph = graph.subgraphs.setdefault(name, DotSubgraph()) if name else DotSubgraph()
                self.take("{")
                self.statements(graph, [*enclosing, subgraph])
                self.take("}")
            elif token.kind == "keyword":
                raise DotError(f"line {token.line}: '{token.text}' statements are not supported")
            elif token.kind == "id":
                self.node_or_edge(graph, enclosing)
            else:
                raise DotError(f"line {token.line}: unexpected {token.text!r}")
            self.accept(";")

    def node_or_edge(self, graph: DotGraph, enclosing: list[DotSubgraph]) -> None:
        names = [self.node_id()]
        while self.accept("->"):
            names.append(self.node_id())
        line = self.tokens[self.pos - 1].line
        attrs = self.attributes() if self.peek() is not None and self.peek().kind == "[" else {}
        for name in names:
            if name not in graph.node_attrs:
                graph.nodes.append(name)
                graph.node_attrs[name] = {}
            for subgraph in enclosing:
                subgraph.nodes.add(name)
        if len(names) == 1:
            graph.node_attrs[names[0]].update(attrs)
            return
        for tail, head in zip(names, names[1:]):
            graph.edges.append(DotEdge(tail, head, dict(attrs), line))
            for subgraph in enclosing:
                subgraph.edges.add(len(graph.edges) - 1)

    def node_id(self) -> str:
        token = self.take("id")
        if self.peek() is not None and self.peek().kind == ":":
            raise DotError(f"line {token.line}: node ports are not supported")
        return token.text

    def attributes(self) -> dict[str, str]:
        attrs: dict[str, str] = {}
        while self.accept("["):
            while not self.accept("]"):
                key = self.take("id")
                self.take("=")
                attrs[key.text] = self.take("id").text
                if not self.accept(","):
                    self.accept(";")
        return attrs


def parse_dot(text: str) -> list[DotGraph]:
    """All graphs in ``text``, in file order."""
    return _Parser(text).graphs()
