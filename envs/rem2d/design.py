"""The gym-rem 2D design space: a direct tree encoding of modules.

A design is the root module, a plain JSON-able dict (nested, no ids)::

    {"shape": "rectangle", "width": 0.8, "height": 0.6,
     "children": {"left": {"shape": "circle", "radius": 0.3, "children": {}},
                  "top":  {...}}}

- ``shape`` is ``"rectangle"`` (keys ``width``, ``height`` in [0.5, 1.0]) or
  ``"circle"`` (key ``radius`` in [0.25, 0.5]); no other keys are allowed, so
  one robot has exactly one serialised form.
- ``children`` maps connection sites of this module (``"left"``, ``"right"``,
  ``"top"``) to child modules; every site holds at most one child. Each child
  hangs from its parent by one revolute joint.
- At most 40 modules; depth (joints on the longest root-to-leaf path) at most 7.

Modules are visited depth first, parent before children, children in site
order left, right, top (:func:`iter_modules`); this order numbers the joints
and decides which joints the controller drives. Dict order is never used.

Mutation follows upstream gym_rem2D's direct encoding (``mutateNode``): per
module, each child subtree is removed with probability ``morph_prob / 2 / n``,
each free site grows a new random module with probability ``morph_prob / n``
(``n`` = current module count), then each size parameter is perturbed with
probability ``param_prob`` by a Gaussian of ``sigma`` x its range and clipped.
Upstream cannot remove the root's children (its depth check looks at the
parent); here any module but the root can be removed, as its comment intends.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.base import Design, InvalidDesign
from envs.module_tree import ModuleVisit, count_modules, validate_tree

SITES: tuple[str, ...] = ("left", "right", "top")
MAX_MODULES = 40
MAX_DEPTH = 7

# Size parameters per shape and their ranges (upstream Standard2D / Circular2D).
SIZE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "rectangle": {"width": (0.5, 1.0), "height": (0.5, 1.0)},
    "circle": {"radius": (0.25, 0.5)},
}
SHAPES: tuple[str, ...] = tuple(SIZE_RANGES)

# sample_design draws the number of modules uniformly from this closed range:
# from the smallest robot that can move (2 modules, 1 joint) to a little more
# than the 8 joints the controller drives, around the size upstream's random
# initialisation grows (about 6 modules).
SAMPLE_MODULES: tuple[int, int] = (2, 12)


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


def _validate_module(module: Any, path: str) -> None:
    if not isinstance(module, dict):
        raise InvalidDesign(f"malformed design: {path} is a {type(module).__name__}, not a module dict")
    shape = module.get("shape")
    if shape not in SIZE_RANGES:
        raise InvalidDesign(f"unknown shape {shape!r} at {path}; shapes are {list(SHAPES)}")
    ranges = SIZE_RANGES[shape]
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
        if not (low <= value <= high):  # also rejects NaN
            raise InvalidDesign(f"size out of range: {path} {name} = {value} not in [{low}, {high}]")
    children = module["children"]
    if not isinstance(children, dict):
        raise InvalidDesign(f"malformed design: {path} children is a {type(children).__name__}, not a dict")
    for site in children:
        if site not in SITES:
            raise InvalidDesign(f"bad site name {site!r} at {path}; sites are {list(SITES)}")


def random_module(rng: np.random.Generator) -> dict[str, Any]:
    """A childless module: shape uniform (as upstream's 4 + 4 module list), sizes uniform."""
    shape = SHAPES[int(rng.integers(len(SHAPES)))]
    module: dict[str, Any] = {"shape": shape}
    for name, (low, high) in SIZE_RANGES[shape].items():
        module[name] = float(rng.uniform(low, high))
    module["children"] = {}
    return module


def random_design(rng: np.random.Generator, n_modules: int) -> Design:
    """A random tree of exactly ``n_modules`` modules.

    Grown from a random root by attaching each new module at a free site drawn
    uniformly from all free sites that stay within the depth limit.
    """
    if not 1 <= n_modules <= MAX_MODULES:
        raise ValueError(f"n_modules must be in [1, {MAX_MODULES}], got {n_modules}")
    root = random_module(rng)
    placed: list[tuple[dict[str, Any], int]] = [(root, 0)]
    while len(placed) < n_modules:
        free = [
            (module, depth, site)
            for module, depth in placed
            if depth < MAX_DEPTH
            for site in SITES
            if site not in module["children"]
        ]
        parent, depth, site = free[int(rng.integers(len(free)))]
        child = random_module(rng)
        parent["children"][site] = child
        placed.append((child, depth + 1))
    return canonical(root)


def sample_design(rng: np.random.Generator) -> Design:
    """A random design with a module count uniform in :data:`SAMPLE_MODULES`."""
    low, high = SAMPLE_MODULES
    return random_design(rng, int(rng.integers(low, high + 1)))


def canonical(module: dict[str, Any]) -> Design:
    """The same tree with children stored in SITES order (readable, stable JSON)."""
    children = module["children"]
    out = {key: value for key, value in module.items() if key != "children"}
    out["children"] = {site: canonical(children[site]) for site in SITES if site in children}
    return out


@dataclass(frozen=True)
class MutationRates:
    """Upstream defaults: parameter and morphology probability 0.01, sigma 0.1."""

    param_prob: float = 0.01
    morph_prob: float = 0.01
    sigma: float = 0.1


def mutate_design(design: Design, rng: np.random.Generator, rates: MutationRates) -> Design:
    """One upstream-style mutation of a copy of ``design`` (may equal the input)."""
    child = canonical(design)  # a full copy: sizes are immutable floats
    n_modules = count_modules(child)

    def visit(module: dict[str, Any], depth: int) -> None:
        nonlocal n_modules
        children = module["children"]
        for site in SITES:
            if site not in children:
                continue
            if rng.random() < rates.morph_prob / 2 / n_modules:
                n_modules -= count_modules(children.pop(site))
            else:
                visit(children[site], depth + 1)
        for site in SITES:
            if site in children:
                continue
            if n_modules < MAX_MODULES and depth < MAX_DEPTH and rng.random() < rates.morph_prob / n_modules:
                children[site] = random_module(rng)
                n_modules += 1
        for name, (low, high) in SIZE_RANGES[module["shape"]].items():
            if rng.random() < rates.param_prob:
                perturbed = module[name] + rng.normal(0.0, rates.sigma * (high - low))
                module[name] = float(min(max(perturbed, low), high))

    visit(child, 0)
    return canonical(child)

