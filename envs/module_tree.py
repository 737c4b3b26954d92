"""What the two modular-robot problems (rem2d, rem3d) share: designs as trees of modules.

A design is a nested dict whose every module has a ``children`` mapping from
connection site to child module. The walk that validates one is written once
here; each problem supplies its own check of a single module.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from coopt.envs.base import Design, InvalidDesign


@dataclass(frozen=True)
class ModuleVisit:
    """One module met by a problem's ``iter_modules`` walk (its own visit order).

    ``parent`` is the index (in visit order) of the parent module, -1 for the
    root; ``site`` is the parent's site this module hangs from (None for root).
    """

    index: int
    parent: int
    site: str | None
    depth: int
    module: dict[str, Any]


def count_modules(design: Design) -> int:
    """Number of modules in a validated design."""
    return 1 + sum(count_modules(child) for child in design["children"].values())


def validate_tree(design: Any, max_modules: int, max_depth: int, validate_module: Callable[[Any, str], None]) -> None:
    """Raise :class:`InvalidDesign` naming the first broken rule and where it is.

    ``validate_module(module, path)`` checks one module (and that it has a
    ``children`` dict). The walk stops as soon as the module or depth limit is
    passed, so even a self-referencing dict is rejected instead of recursing forever.
    """
    stack: list[tuple[Any, str, int]] = [(design, "root", 0)]
    n_modules = 0
    while stack:
        module, path, depth = stack.pop()
        n_modules += 1
        if n_modules > max_modules:
            raise InvalidDesign(f"too many modules: more than {max_modules}")
        if depth > max_depth:
            raise InvalidDesign(f"too deep: {path} is at depth {depth}, max depth is {max_depth}")
        validate_module(module, path)
        for site, child in module["children"].items():
            stack.append((child, f"{path}.{site}", depth + 1))
