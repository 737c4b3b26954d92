"""Mutation and crossover of rem3d genomes, as in the study's design GA.

Mutation (the study's, minus its controller genes): with probability
``morph_prob`` one structural operator, chosen uniformly, is applied to a
copy of the genome; otherwise the copy is returned unchanged.

- ``add``: a random new module at a free site drawn uniformly from all free
  sites within the depth limit; nothing happens when the genome already has
  MAX_MODULES modules.
- ``remove``: a uniformly drawn non-root module is removed with its subtree;
  nothing happens to a lone root.
- ``rotate``: a uniformly drawn module (the root included) gets one of the
  three other rotations.

The study's mutation also perturbed inherited controller genes; here every
design's controller is trained from scratch, so those genes do not exist.

Crossover is one-point subtree crossover: a uniformly drawn non-root module
of the first parent is replaced by a copy of a subtree of the second parent,
drawn uniformly among those that keep the child within the module and depth
limits (a single module always fits). A lone-root first parent has no cut
point and is returned as it is.

Operators work on the genome, so an added module may land where assembly
prunes it, and a removed or rotated module may already be pruned: such a
child has its parent's body. :class:`~envs.rem3d.problem.Rem3DProblem`
decides what to do about that (its ``force_change`` parameter).
"""

from __future__ import annotations

import numpy as np

from envs.base import Design
from envs.module_tree import count_modules
from envs.rem3d.design import (
    MAX_DEPTH,
    MAX_MODULES,
    ROTATIONS,
    canonical,
    free_sites,
    iter_modules,
    random_module,
    subtree_height,
)

OPERATORS: tuple[str, ...] = ("add", "remove", "rotate")


def mutate_design(design: Design, rng: np.random.Generator, morph_prob: float) -> Design:
    """One study-style mutation of a copy of a validated ``design`` (may equal the input)."""
    child = canonical(design)
    if rng.random() >= morph_prob:
        return child
    operator = OPERATORS[int(rng.integers(len(OPERATORS)))]
    if operator == "add":
        if count_modules(child) < MAX_MODULES:
            sites = free_sites(child)
            parent, site = sites[int(rng.integers(len(sites)))]
            parent["children"][site] = random_module(rng)
    elif operator == "remove":
        visits = list(iter_modules(child))
        if len(visits) > 1:
            visit = visits[int(rng.integers(1, len(visits)))]  # the root is visit 0
            visits[visit.parent].module["children"].pop(visit.site)
    else:
        modules = [visit.module for visit in iter_modules(child)]
        module = modules[int(rng.integers(len(modules)))]
        module["rotation"] = (module["rotation"] + int(rng.integers(1, ROTATIONS))) % ROTATIONS
    return canonical(child)


def crossover_designs(a: Design, b: Design, rng: np.random.Generator) -> Design:
    """One-point subtree crossover: ``a`` with one of its subtrees replaced by one of ``b``'s."""
    child = canonical(a)
    visits = list(iter_modules(child))
    if len(visits) == 1:
        return child
    cut = visits[int(rng.integers(1, len(visits)))]  # the root is visit 0
    room = MAX_MODULES - count_modules(child) + count_modules(cut.module)
    donors = [
        visit.module
        for visit in iter_modules(b)
        if cut.depth + subtree_height(visit.module) <= MAX_DEPTH and count_modules(visit.module) <= room
    ]
    donor = donors[int(rng.integers(len(donors)))]
    visits[cut.parent].module["children"][cut.site] = canonical(donor)
    return canonical(child)
