"""The gym-rem 3D design space: a direct tree encoding of cube and servo modules.

A design is the root module, a plain JSON-able dict (nested, no ids)::

    {"module": "rect", "rotation": 0,
     "children": {"front": {"module": "servo", "rotation": 1, "children": {}},
                  "top":   {...}}}

- ``module`` is ``"rect"`` (a 0.061 m cube) or ``"servo"`` (two links and a
  revolute joint; children hang from the moving link).
- Sites are the study's connections, named in the module's own frame
  (gym_rem/morph/three/rect.py:54-60, servo.py:152-156), in the study's
  order: a rect's ``front`` (+x), ``left`` (+y), ``back`` (-x), ``right``
  (-y), ``top`` (+z); a servo's ``top`` (+z), ``bottom`` (-z), ``front`` (+x).
  A rect faces its parent with its -z face and a servo with its -x face
  (their ``connection_axis``), so a child cube's ``top`` is the face away
  from its parent; the root's frame is the world's (z up), so a root cube
  has the four sides and the top, and a rotation-0 servo on its ``front``
  has its ``top`` up.
- ``rotation`` in 0..3 turns the module by that many 90-degree steps about
  its connection axis (rect.py:70-72, servo.py:164-166); for a root cube
  that is the vertical.
- ``children`` maps free sites of this module to child modules; every site
  holds at most one child. No other keys are allowed, so one tree has one
  serialised form.
- At most 20 modules; depth (edges on the longest root-to-leaf path) at most 4.

This is the *genome*. Modules that overlap another module or the plane when
the robot is assembled are left out of the body (:mod:`coopt.envs.rem3d.assembly`)
but stay in the genome, as upstream gym-rem prunes a private copy at reset.

Modules are visited breadth first, parent before children, children in the
module type's site order (:func:`iter_modules`), the order in which the
study spawns and prunes them. The controller's rows follow another order,
the study's: the genome's servos depth first (:func:`genome_servos`).
Dict order is never used.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Any

import numpy as np

from coopt.envs.base import Design, InvalidDesign
from coopt.envs.module_tree import ModuleVisit, validate_tree

SITES: dict[str, tuple[str, ...]] = {
    "rect": ("front", "left", "back", "right", "top"),  # x_plus, y_plus, x_minus, y_minus, z_plus
    "servo": ("top", "bottom", "front"),  # z_plus, z_minus, x_plus
}
MODULE_TYPES: tuple[str, ...] = tuple(SITES)
ROTATIONS = 4
MAX_MODULES = 20
MAX_DEPTH = 4


def iter_modules(design: Design) -> Iterator[ModuleVisit]:
    """Modules of an already validated design, breadth first, sites in SITES order."""
    queue: deque[tuple[int, str | None, int, dict[str, Any]]] = deque([(-1, None, 0, design)])
    index = 0
    while queue:
        parent, site, depth, module = queue.popleft()
        yield ModuleVisit(index, parent, site, depth, module)
        children = module["children"]
        for child_site in SITES[module["module"]]:
            if child_site in children:
                queue.append((index, child_site, depth + 1, children[child_site]))
        index += 1


def genome_servos(design: Design) -> list[dict[str, Any]]:
    """The genome's servos depth first (pre-order, children in site order), within MAX_DEPTH.

    The study hands controller rows to the genome's nodes in this order, the
    root at depth 0 and nodes down to depth 4 included, pruned or not
    (modular_er/eval.py:196-226, 276-289, called with max_depth=4); one row
    per servo, so this list's length is the controller's size.
    """
    servos: list[dict[str, Any]] = []
    stack: list[tuple[dict[str, Any], int]] = [(design, 0)]
    while stack:
        module, depth = stack.pop()
        if module["module"] == "servo":
            servos.append(module)
        if depth < MAX_DEPTH:
            children = module["children"]
            stack.extend((children[site], depth + 1) for site in reversed(SITES[module["module"]]) if site in children)
    return servos


def subtree_height(design: Design) -> int:
    """Edges on the longest path from ``design`` down to a leaf."""
    return max((1 + subtree_height(child) for child in design["children"].values()), default=0)


def validate_design(design: Any) -> None:
    """Raise :class:`InvalidDesign` naming the first broken rule and where it is."""
    validate_tree(design, MAX_MODULES, MAX_DEPTH, _validate_module)


def _validate_module(module: Any, path: str) -> None:
    if not isinstance(module, dict):
        raise InvalidDesign(f"malformed design: {path} is a {type(module).__name__}, not a module dict")
    expected = {"module", "rotation", "children"}
    missing = expected - module.keys()
    if missing:
        raise InvalidDesign(f"malformed design: {path} lacks {sorted(missing)}")
    extra = module.keys() - expected
    if extra:
        raise InvalidDesign(f"malformed design: {path} has unknown keys {sorted(map(str, extra))}")
    kind = module["module"]
    if kind not in SITES:
        raise InvalidDesign(f"unknown module {kind!r} at {path}; modules are {list(MODULE_TYPES)}")
    rotation = module["rotation"]
    if isinstance(rotation, bool) or not isinstance(rotation, int) or not 0 <= rotation < ROTATIONS:
        raise InvalidDesign(f"bad rotation at {path}: {rotation!r} is not an integer in 0..{ROTATIONS - 1}")
    children = module["children"]
    if not isinstance(children, dict):
        raise InvalidDesign(f"malformed design: {path} children is a {type(children).__name__}, not a dict")
    for site in children:
        if site not in SITES[kind]:
            raise InvalidDesign(f"bad site name {site!r} at {path}; a {kind} has sites {list(SITES[kind])}")


def new_module(rng: np.random.Generator) -> dict[str, Any]:
    """A childless module of a uniformly drawn type, at rotation 0.

    The study's new modules are ``np.random.choice([Rect, Servo])()``, built
    with their constructors' default rotation 0 (modular_er/encoding/direct.py,
    lines 71 and 148); only the rotate mutation turns a module.
    """
    return {"module": MODULE_TYPES[int(rng.integers(len(MODULE_TYPES)))], "rotation": 0, "children": {}}


def free_sites(design: Design, max_depth: int = MAX_DEPTH) -> list[tuple[dict[str, Any], str]]:
    """(module, site) pairs where a child could be attached within ``max_depth``, in visit order."""
    return [
        (visit.module, site)
        for visit in iter_modules(design)
        if visit.depth < max_depth
        for site in SITES[visit.module["module"]]
        if site not in visit.module["children"]
    ]


def random_design(rng: np.random.Generator, n_modules: int) -> Design:
    """A random tree of exactly ``n_modules`` modules, grown as the study grows one.

    The root is a ``rect`` at rotation 0; each further module (:func:`new_module`)
    is attached at a free site drawn uniformly from all free sites that stay
    within the depth limit (direct.py:131-150).
    """
    if not 1 <= n_modules <= MAX_MODULES:
        raise ValueError(f"n_modules must be in [1, {MAX_MODULES}], got {n_modules}")
    root: dict[str, Any] = {"module": "rect", "rotation": 0, "children": {}}
    for _ in range(n_modules - 1):
        sites = free_sites(root)
        parent, site = sites[int(rng.integers(len(sites)))]
        parent["children"][site] = new_module(rng)
    return canonical(root)


def sample_design(rng: np.random.Generator) -> Design:
    """A random design of 2..MAX_MODULES modules, the count uniform.

    The study adds ``np.random.randint(1, max_size)`` modules, 1..19, to the
    root (direct.py:133).
    """
    return random_design(rng, 1 + int(rng.integers(1, MAX_MODULES)))


def canonical(module: dict[str, Any]) -> Design:
    """A copy of the tree with children stored in site order (readable, stable JSON)."""
    children = module["children"]
    return {
        "module": module["module"],
        "rotation": module["rotation"],
        "children": {site: canonical(children[site]) for site in SITES[module["module"]] if site in children},
    }
