"""The gym-rem 2D design space: the study's direct tree encoding of modules.

A design is the root module, a plain JSON-able dict (nested, no ids)::

    {"shape": "rectangle", "width": 0.8, "height": 0.6, "angle": 1.57,
     "amplitude": 0.3, "phase": -0.2, "frequency": 0.05, "offset": 0.4,
     "children": {"left": {"shape": "circle", "radius": 0.3, "angle": 1.2, ..., "children": {}},
                  "top":  {...}}}

Every key is one gene of upstream's ``DirectEncoding`` node
(``Encodings/direct_encoding.py``), so one robot has exactly one serialised form:

- ``shape``: ``"rectangle"`` (``Standard2D``, keys ``width``, ``height``) or
  ``"circle"`` (``Circular2D``, key ``radius``). The root is always a
  rectangle (``DirectTree`` starts from ``module_list[0]``, a ``Standard2D``).
- ``angle``: where the module's side sites sit (see :mod:`.geometry`).
- ``amplitude``, ``phase``, ``frequency``, ``offset``: the module's own
  sinusoid (``Controller/m_controller.py``). The study's CMA-ES overwrites it
  for the first 8 modules in visit order; the others run it (:mod:`.controller`).
- ``children``: connection site (``"left"``, ``"right"``, ``"top"``, upstream's
  names) to child module; each child hangs from its parent by one revolute
  joint. Only rectangles have sites: ``Circular2D`` never sets
  ``connection_type``, so its ``available`` sites are always empty and a
  circle is always a leaf (its angle gene only bounds its offset).

Gene ranges are upstream's clamps (``limitWH``, ``minMax``). A module added by
mutation is upstream's prototype, which is *not* clamped until the module is
first mutated: a fresh rectangle is 0.2 x 0.8 (so width 0.2 is a valid value
too), a fresh circle has radius 0.25, both have angle pi/2; a fresh sinusoid is
uniform in the ranges below, offset in [-pi, pi], and once mutated its offset is
clamped to +-angle/2.

At most 40 modules and depth 7 (``0.cfg``: ``max_size``, ``max_depth``).
Modules are visited depth first, parent before children, children in site
order left, right, top (:func:`iter_modules`), upstream's ``Connection`` enum
order. (Upstream orders siblings by when they were added, which is that order
unless a site was emptied and filled again; dict order is never used here.)

Random designs and mutation follow ``DirectEncoding.mutateNode`` exactly,
including its side effects (see :func:`mutate_design`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopt.envs.base import Design, InvalidDesign
from coopt.envs.module_tree import ModuleVisit, count_modules, validate_tree

SITES: tuple[str, ...] = ("left", "right", "top")
MAX_MODULES = 40
MAX_DEPTH = 7

# Body genes per shape and their clamp ranges (Standard2D / Circular2D limitWH).
BODY_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "rectangle": {"width": (0.5, 1.0), "height": (0.5, 1.0), "angle": (0.0, math.pi)},
    "circle": {"radius": (0.25, 0.5), "angle": (math.pi / 4, 2 * math.pi)},
}
# Upstream's prototypes (Standard2D / Circular2D __init__): what a new module starts as.
FRESH_BODY: dict[str, dict[str, float]] = {
    "rectangle": {"width": 0.2, "height": 0.8, "angle": math.pi / 2},
    "circle": {"radius": 0.25, "angle": math.pi / 2},
}
# Sinusoid genes and their ranges (m_controller.Controller: MAX_AMP, MAX_PHASE, MAX_FREQ, MAX_OFFSET).
WAVE_RANGES: dict[str, tuple[float, float]] = {
    "amplitude": (0.0, 1.0),
    "phase": (-1.0, 1.0),
    "frequency": (-0.1, 0.1),
    "offset": (-math.pi, math.pi),
}
SHAPES: tuple[str, ...] = tuple(BODY_RANGES)

# Upstream's random individual: the root prototype mutated 5 times at rates 0.5
# (DirectEncoding.__init__: ``for i in range(5): self.mutate(0.5, 0.5, 0.5)``).
INIT_MUTATIONS = 5
INIT_RATE = 0.5


def iter_modules(design: Design) -> Iterator[ModuleVisit]:
    """Modules of an already validated design, depth first, sites in SITES order."""
    stack: list[tuple[int, str | None, int, dict[str, Any]]] = [(-1, None, 0, design)]
    index = 0
    while stack:
        parent, site, depth, module = stack.pop()
        yield ModuleVisit(index, parent, site, depth, module)
        children = module["children"]
        for child_site in reversed(SITES):
            if child_site in children:
                stack.append((index, child_site, depth + 1, children[child_site]))
        index += 1


def validate_design(design: Any) -> None:
    """Raise :class:`InvalidDesign` naming the first broken rule and where it is."""
    validate_tree(design, MAX_MODULES, MAX_DEPTH, _validate_module)
    if design["shape"] != "rectangle":
        raise InvalidDesign(f"root is a {design['shape']}; upstream's root is always a rectangle")


def _validate_module(module: Any, path: str) -> None:
    if not isinstance(module, dict):
        raise InvalidDesign(f"malformed design: {path} is a {type(module).__name__}, not a module dict")
    shape = module.get("shape")
    if shape not in BODY_RANGES:
        raise InvalidDesign(f"unknown shape {shape!r} at {path}; shapes are {list(SHAPES)}")
    ranges = {**BODY_RANGES[shape], **WAVE_RANGES}
    expected = {"shape", "children", *ranges}
    missing = expected - module.keys()
    if missing:
        raise InvalidDesign(f"malformed design: {path} ({shape}) lacks {sorted(missing)}")
    extra = module.keys() - expected
    if extra:
        raise InvalidDesign(f"malformed design: {path} ({shape}) has unknown keys {sorted(map(str, extra))}")
    for name, (low, high) in ranges.items():
        value = module[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidDesign(f"malformed design: {path} {name} is {value!r}, not a number")
        if not (low <= value <= high) and value != FRESH_BODY[shape].get(name):  # also rejects NaN
            raise InvalidDesign(f"gene out of range: {path} {name} = {value} not in [{low}, {high}]")
    children = module["children"]
    if not isinstance(children, dict):
        raise InvalidDesign(f"malformed design: {path} children is a {type(children).__name__}, not a dict")
    if shape == "circle" and children:
        raise InvalidDesign(f"circle with children at {path}; upstream's circles have no connection sites")
    for site in children:
        if site not in SITES:
            raise InvalidDesign(f"bad site name {site!r} at {path}; sites are {list(SITES)}")


def fresh_module(rng: np.random.Generator, shape: str | None = None) -> dict[str, Any]:
    """A childless upstream prototype: shape uniform (the 4 + 4 module list), fresh sinusoid."""
    if shape is None:
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
    module: dict[str, Any] = {"shape": shape, **FRESH_BODY[shape]}
    for name, (low, high) in WAVE_RANGES.items():
        module[name] = float(rng.uniform(low, high))
    module["children"] = {}
    return module


def random_module(rng: np.random.Generator, shape: str | None = None) -> dict[str, Any]:
    """A childless module with every gene uniform in its clamp range (not an upstream prototype)."""
    if shape is None:
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
    module: dict[str, Any] = {"shape": shape}
    for name, (low, high) in {**BODY_RANGES[shape], **WAVE_RANGES}.items():
        module[name] = float(rng.uniform(low, high))
    module["children"] = {}
    return module


def random_design(rng: np.random.Generator, n_modules: int) -> Design:
    """A tree of exactly ``n_modules`` :func:`random_module` modules, for benchmarks and tests.

    Grown from a rectangle root by attaching each new module at a free site drawn
    uniformly from all free sites that stay within the depth limit. A tree that
    runs out of free sites before it has ``n_modules`` (its last free sites
    filled by leaves, or at the depth limit) is drawn again from a new root.
    """
    if not 1 <= n_modules <= MAX_MODULES:
        raise ValueError(f"n_modules must be in [1, {MAX_MODULES}], got {n_modules}")
    while True:
        root = random_module(rng, "rectangle")
        placed: list[tuple[dict[str, Any], int]] = [(root, 0)]
        while len(placed) < n_modules:
            free = [
                (module, depth, site)
                for module, depth in placed
                if depth < MAX_DEPTH and module["shape"] == "rectangle"
                for site in SITES
                if site not in module["children"]
            ]
            if not free:
                break
            parent, depth, site = free[int(rng.integers(len(free)))]
            # A circle (always a leaf) on the last free site would leave nowhere to grow.
            child = random_module(rng, "rectangle" if len(free) == 1 and len(placed) + 1 < n_modules else None)
            parent["children"][site] = child
            placed.append((child, depth + 1))
        if len(placed) == n_modules:
            return canonical(root)


def sample_design(rng: np.random.Generator) -> Design:
    """Upstream's random individual: a fresh rectangle root mutated 5 times at rates 0.5."""
    design = fresh_module(rng, "rectangle")
    rates = MutationRates(INIT_RATE, INIT_RATE, INIT_RATE)
    for _ in range(INIT_MUTATIONS):
        design = mutate_design(design, rng, rates)
    return design


def canonical(module: dict[str, Any]) -> Design:
    """The same tree with children stored in SITES order (readable, stable JSON)."""
    children = module["children"]
    out = {key: value for key, value in module.items() if key != "children"}
    out["children"] = {site: canonical(children[site]) for site in SITES if site in children}
    return out


@dataclass(frozen=True)
class MutationRates:
    """Upstream's ``mutation_prob``, ``morphmutation_prob`` and ``mutation_sigma`` (0.cfg: 0.01, 0.01, 0.1)."""

    param_prob: float = 0.01
    morph_prob: float = 0.01
    sigma: float = 0.1


def _clamp(value: float, low: float, high: float) -> float:
    return float(min(max(value, low), high))


def mutate_design(design: Design, rng: np.random.Generator, rates: MutationRates) -> Design:
    """One ``DirectEncoding.mutate`` of a copy of ``design`` (may equal the input).

    Per module, depth first (``mutateNode``, direct_encoding.py:81-112):

    1. each child is removed with its subtree with probability
       ``morph_prob / 2 / n`` (``n`` = current module count), except the
       root's children, which upstream never removes (``depth != 0``) - a root
       child so drawn is also not visited in this pass; otherwise the child is
       visited. Removing a child skips the next child (upstream removes from
       the list it iterates);
    2. each free site (rectangles only) grows a fresh module with probability ``morph_prob / n``
       while fewer than 40 modules and the module is above depth 7; adding one
       skips the next free site (same reason). New modules are not visited;
    3. the module's body genes: with probability ``morph_prob`` each, width,
       height and radius move by a Gaussian of ``sigma``, angle by
       ``sigma * pi``; then all are clamped (so a fresh 0.2 width becomes 0.5);
    4. its sinusoid: with probability ``param_prob`` each gene ``g`` becomes
       ``g + N(g, sigma)`` (``sigma * 0.1`` for frequency; upstream adds a
       Gaussian *centred on g* to g); then all are clamped, the offset to
       ``+-angle / 2``.
    """
    child = canonical(design)  # a full copy: genes are immutable floats
    n_modules = count_modules(child)

    def visit(module: dict[str, Any], depth: int) -> None:
        nonlocal n_modules
        children = module["children"]
        skip = False
        for site in [s for s in SITES if s in children]:
            if skip:
                skip = False
                continue
            if rng.random() < rates.morph_prob / 2 / n_modules:
                if depth != 0:
                    n_modules -= count_modules(children.pop(site))
                    skip = True
            else:
                visit(children[site], depth + 1)
        skip = False
        free = [s for s in SITES if s not in children] if module["shape"] == "rectangle" else []
        for site in free:
            if skip:
                skip = False
                continue
            if n_modules < MAX_MODULES and depth < MAX_DEPTH and rng.random() < rates.morph_prob / n_modules:
                children[site] = fresh_module(rng)
                n_modules += 1
                skip = True
        shape = module["shape"]
        for name, (low, high) in BODY_RANGES[shape].items():
            if rng.random() < rates.morph_prob:
                module[name] = module[name] + rng.normal(0.0, rates.sigma * (math.pi if name == "angle" else 1.0))
            module[name] = _clamp(module[name], low, high)
        for name, (low, high) in WAVE_RANGES.items():
            if rng.random() < rates.param_prob:
                spread = rates.sigma * (0.1 if name == "frequency" else 1.0)
                module[name] = module[name] + rng.normal(module[name], spread)
            if name == "offset":
                low, high = -module["angle"] / 2, module["angle"] / 2
            module[name] = _clamp(module[name], low, high)

    visit(child, 0)
    return canonical(child)
