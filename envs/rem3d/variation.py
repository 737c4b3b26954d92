"""Mutation and crossover of rem3d genomes, as the study's design GA does them.

Facts from the study's code (modular_er/encoding/direct.py unless named):

Mutation: a copy of the genome gets, with probability ``morph_prob`` (0.1 in
the study's configs/shared.cfg), one structural operator drawn uniformly
(line 54, no type weights in its configs); otherwise it is an unchanged copy
(line 170: it mutates when ``random() <= morph_prob``).

- ``add`` (lines 55-78): a new module (:func:`~coopt.envs.rem3d.design.new_module`:
  type uniform, rotation 0) at a free site drawn uniformly from all free
  sites of modules above the depth limit; nothing happens when the genome
  already has MAX_MODULES modules.
- ``remove`` (lines 79-88): a uniformly drawn non-root module is removed with
  its subtree; nothing happens to a lone root.
- ``rotate`` (lines 89-97): a uniformly drawn module (the root included) is
  turned by 0..3 quarter turns drawn uniformly, so one time in four it stays
  as it was.

The study's mutation also perturbs every servo's controller genes (lines
165-168, Gaussian, sigma 0.1 of each range, wave.py:231-248). Those genes
never reach an episode: every training overwrites them with the optimiser's
candidates, which start from the optimiser's own initialisation
(modular_er/eval.py:287-297, 218-221). Here every design's controller is
trained from scratch, so the genes do not exist.

Crossover (lines 181-214): a cut point is drawn uniformly among the first
parent's non-root modules above the depth limit, a donor the same way in the
second parent, and the child is the first parent with the cut's subtree
replaced by a copy of the donor's; modules that end up deeper than the limit
are pruned (direct.py:32-45, applied to every child in modular_er/ea/single.py:109).
A parent without such a module gives no crossover: the child is a copy of
the first parent. The study swaps the two subtrees and keeps both children
of a pair; this function returns the first, and the GA asks for the second
by swapping the parents (the same distribution, drawn with its own cut).
The study has no module limit on crossover children (its genomes can pass
20 modules; the simulator then builds only the first 20 breadth first);
here donors whose pruned copy would take the child past MAX_MODULES are not
drawn, and if none fits the child is a copy of the first parent.

Operators work on the genome, so an added module may land where assembly
prunes it, and a removed or rotated module may already be pruned: such a
child has its parent's body. :class:`~coopt.envs.rem3d.problem.Rem3DProblem`
decides what to do about that (its ``force_change`` parameter).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coopt.envs.base import Design
from coopt.envs.module_tree import count_modules
from coopt.envs.rem3d.design import MAX_DEPTH, MAX_MODULES, ROTATIONS, canonical, free_sites, iter_modules, new_module

OPERATORS: tuple[str, ...] = ("add", "remove", "rotate")


def mutate_design(design: Design, rng: np.random.Generator, morph_prob: float) -> Design:
    """One study-style mutation of a copy of a validated ``design`` (may equal the input)."""
    child = canonical(design)
    if rng.random() > morph_prob:
        return child
    operator = OPERATORS[int(rng.integers(len(OPERATORS)))]
    if operator == "add":
        if count_modules(child) < MAX_MODULES:
            sites = free_sites(child)
            parent, site = sites[int(rng.integers(len(sites)))]
            parent["children"][site] = new_module(rng)
    elif operator == "remove":
        visits = list(iter_modules(child))
        if len(visits) > 1:
            visit = visits[int(rng.integers(1, len(visits)))]  # the root is visit 0
            visits[visit.parent].module["children"].pop(visit.site)
    else:
        modules = [visit.module for visit in iter_modules(child)]
        module = modules[int(rng.integers(len(modules)))]
        module["rotation"] = (module["rotation"] + int(rng.integers(ROTATIONS))) % ROTATIONS
    return canonical(child)


def crossover_designs(a: Design, b: Design, rng: np.random.Generator) -> Design:
    """One-point subtree crossover: ``a`` with one of its subtrees replaced by one of ``b``'s."""
    child = canonical(a)
    visits = list(iter_modules(child))
    cuts = [visit for visit in visits if 0 < visit.depth < MAX_DEPTH]
    donors = [visit for visit in iter_modules(b) if 0 < visit.depth < MAX_DEPTH]
    if not cuts or not donors:
        return child
    cut = cuts[int(rng.integers(len(cuts)))]
    room = MAX_MODULES - count_modules(child) + count_modules(cut.module)
    pruned = [_truncated(donor.module, MAX_DEPTH - cut.depth) for donor in donors]
    fitting = [subtree for subtree in pruned if count_modules(subtree) <= room]
    if not fitting:
        return child
    visits[cut.parent].module["children"][cut.site] = fitting[int(rng.integers(len(fitting)))]
    return canonical(child)


def _truncated(module: dict[str, Any], height: int) -> dict[str, Any]:
    """A copy of ``module``'s subtree without the modules more than ``height`` edges below it."""
    children = module["children"] if height > 0 else {}
    return {
        "module": module["module"],
        "rotation": module["rotation"],
        "children": {site: _truncated(child, height - 1) for site, child in children.items()},
    }
