"""rem3d genomes: sampling, validation, mutation and crossover (no simulator)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from coopt.envs.base import InvalidDesign
from coopt.envs.module_tree import count_modules
from coopt.envs.registry import make_problem
from coopt.envs.rem3d import design as encoding
from coopt.envs.rem3d.design import MAX_DEPTH, MAX_MODULES, iter_modules, random_design
from coopt.envs.rem3d.problem import Rem3DProblem
from coopt.envs.rem3d.variation import crossover_designs, mutate_design


def module(kind: str, rotation: int = 0, **children):
    return {"module": kind, "rotation": rotation, "children": children}


def depth(design) -> int:
    return max(visit.depth for visit in iter_modules(design))


def chain(n: int) -> dict:
    """n rects, each on the front of the last (depth n - 1)."""
    design = module("rect")
    for _ in range(n - 1):
        design = module("rect", front=design)
    return design


def test_samples_are_valid_json_trees_within_the_limits():
    problem = Rem3DProblem()
    rng = np.random.default_rng(0)
    designs = [problem.sample_design(rng) for _ in range(300)]
    assert max(count_modules(d) for d in designs) <= MAX_MODULES
    for design in designs:
        problem.validate(design)
        assert json.loads(json.dumps(design)) == design
        assert depth(design) <= MAX_DEPTH
    assert {m["module"] for d in designs for m in (v.module for v in iter_modules(d))} == {"rect", "servo"}


def test_random_designs_grow_as_the_studys():
    # modular_er/encoding/direct.py:131-150: root = Rect() (rotation 0), then randint(1, max_size) = 1..19
    # modules, each np.random.choice([Rect, Servo])() (rotation 0) at a uniformly drawn free site.
    rng = np.random.default_rng(10)
    designs = [encoding.sample_design(rng) for _ in range(2000)]
    sizes = np.array([count_modules(d) for d in designs])
    assert sizes.min() == 2 and sizes.max() == MAX_MODULES
    assert abs(np.mean(sizes) - 11.0) < 0.3  # uniform over 2..20
    assert all(d["module"] == "rect" for d in designs)
    assert all(v.module["rotation"] == 0 for d in designs for v in iter_modules(d))
    kinds = [v.module["module"] for d in designs for v in iter_modules(d) if v.depth > 0]
    assert abs(kinds.count("servo") / len(kinds) - 0.5) < 0.02


def test_breadth_first_order_numbers_modules_level_by_level():
    design = module("rect", front=module("servo", top=module("rect")), top=module("servo"))
    order = [(v.index, v.parent, v.site, v.depth, v.module["module"]) for v in iter_modules(design)]
    assert order == [
        (0, -1, None, 0, "rect"),
        (1, 0, "front", 1, "servo"),
        (2, 0, "top", 1, "servo"),
        (3, 1, "top", 2, "rect"),
    ]


@pytest.mark.parametrize(
    ("design", "message"),
    [
        (["rect"], "root is a list, not a module dict"),
        (module("wheel"), "unknown module 'wheel' at root"),
        (module("rect", 4), "bad rotation at root: 4"),
        (module("rect", True), "bad rotation at root: True"),
        ({"module": "rect", "children": {}}, "root lacks ['rotation']"),
        ({**module("rect"), "size": 1}, "root has unknown keys ['size']"),
        (
            module("servo", left=module("rect")),
            "bad site name 'left' at root; a servo has sites ['top', 'bottom', 'front']",
        ),
        (module("rect", front=module("rect", top=module("rect", 7))), "bad rotation at root.front.top: 7"),
        (chain(MAX_DEPTH + 2), "too deep"),
    ],
)
def test_validate_names_the_broken_rule_and_where(design, message):
    with pytest.raises(InvalidDesign, match=re.escape(message)):
        Rem3DProblem().validate(design)


def test_twenty_module_limit():
    arms = {
        site: module("rect", front=module("rect"), left=module("rect"), right=module("rect"))
        for site in ("front", "left", "back", "right", "top")
    }
    over = module("rect", **arms)  # 1 + 5 + 15 = 21 modules
    with pytest.raises(InvalidDesign, match=f"too many modules: more than {MAX_MODULES}"):
        Rem3DProblem().validate(over)
    arms["top"] = module("rect", front=module("rect"), left=module("rect"))
    Rem3DProblem().validate(module("rect", **arms))  # 20 modules are fine
    with pytest.raises(ValueError, match="n_modules"):
        random_design(np.random.default_rng(0), MAX_MODULES + 1)


def test_mutation_is_usually_a_copy_as_in_the_study():
    design = module("rect", front=module("servo"), left=module("rect"))
    rng = np.random.default_rng(1)
    children = [mutate_design(design, rng, morph_prob=0.1) for _ in range(2000)]
    unchanged = np.mean([child == design for child in children])
    assert 0.87 < unchanged < 0.93
    assert design == module("rect", front=module("servo"), left=module("rect"))  # input untouched


def test_mutation_and_crossover_stay_within_the_limits():
    rng = np.random.default_rng(2)
    designs = [random_design(rng, n) for n in (1, 5, 12, MAX_MODULES, MAX_MODULES)]
    problem = Rem3DProblem(morph_mutation_prob=1.0, force_change=False)
    children = []
    for _ in range(300):
        a, b = (designs[i] for i in rng.choice(len(designs), 2))
        child = problem.mutate(problem.crossover(a, b, rng), rng)
        problem.validate(child)
        children.append(child)
        designs.append(child)
    assert max(count_modules(c) for c in children) == MAX_MODULES  # the limits were reached, not passed
    assert max(depth(c) for c in children) == MAX_DEPTH


def test_each_operator_does_what_it_says():
    # direct.py:54-97: add / remove / rotate drawn uniformly; an added module is at rotation 0;
    # a rotation adds randint(0, 4) quarter turns, so a quarter of rotations change nothing.
    design = module("rect", front=module("servo", front=module("rect")))
    rng = np.random.default_rng(4)
    seen = {"add": 0, "remove": 0, "rotate": 0, "unchanged": 0}
    for _ in range(3000):
        child = mutate_design(design, rng, morph_prob=1.0)
        n = count_modules(child)
        if n == 4:
            assert all(v.module["rotation"] == 0 for v in iter_modules(child))
            seen["add"] += 1
        elif n < 3:
            seen["remove"] += 1
        else:
            rotations = [v.module["rotation"] for v in iter_modules(child)]
            assert sum(r != 0 for r in rotations) <= 1
            seen["rotate" if any(rotations) else "unchanged"] += 1
    assert all(abs(seen[op] / 3000 - 1 / 3) < 0.03 for op in ("add", "remove")), seen
    assert abs(seen["unchanged"] / 3000 - 1 / 12) < 0.015, seen


def test_crossover_grafts_a_subtree_of_the_second_parent_into_the_first():
    a = module("rect", front=module("rect", front=module("rect")))
    b = module("servo", 2, top=module("servo", 1))
    rng = np.random.default_rng(5)
    for _ in range(50):
        child = crossover_designs(a, b, rng)
        assert child["module"] == "rect"  # the first parent's root stays
        kinds = [v.module["module"] for v in iter_modules(child)]
        assert "servo" in kinds and kinds.count("rect") in (1, 2)
    assert crossover_designs(module("servo"), b, rng) == module("servo")  # no cut point


def test_crossover_cuts_and_donates_only_non_root_modules_above_the_depth_limit():
    # direct.py:187-192: both lists keep modules with depth < max_depth (4) and skip index 0, the root;
    # the graft is pruned to the depth limit afterwards (direct.py:32-45, modular_er/ea/single.py:109).
    a = chain(MAX_DEPTH + 1)  # rects at depths 0..4
    b = module(
        "servo",
        3,
        front=module("servo", 1, front=module("servo", 2, front=module("servo", 1, front=module("servo", 1)))),
    )
    rng = np.random.default_rng(9)
    cut_depths, depths = set(), set()
    for _ in range(400):
        child = crossover_designs(a, b, rng)
        assert all(v.module["rotation"] != 3 for v in iter_modules(child))  # b's root is never donated
        first_servo = min(v.depth for v in iter_modules(child) if v.module["module"] == "servo")
        cut_depths.add(first_servo)
        depths.add(depth(child))
    assert cut_depths == {1, 2, 3}  # never at the depth-4 leaf
    # b's depth-1 graft has 3 modules below it: at cut depth 3 it is pruned to fit, not refused
    assert max(depths) == MAX_DEPTH
    assert crossover_designs(a, module("rect"), rng) == a  # a lone-root donor: no crossover


def test_crossover_respects_the_depth_limit_at_the_cut():
    deep = chain(MAX_DEPTH + 1)  # depth 4
    rng = np.random.default_rng(6)
    for _ in range(100):
        assert depth(crossover_designs(deep, deep, rng)) <= MAX_DEPTH


def test_same_rng_same_children():
    problem = Rem3DProblem()
    design = random_design(np.random.default_rng(7), 8)
    first = [problem.mutate(design, np.random.default_rng(s)) for s in range(10)]
    again = [problem.mutate(design, np.random.default_rng(s)) for s in range(10)]
    assert first == again


def test_force_change_always_changes_the_body():
    problem = Rem3DProblem()
    rng = np.random.default_rng(8)
    for n in (1, 3, 10, 20):
        design = random_design(rng, n)
        parent = problem.assemble(design).signature()
        for _ in range(20):
            assert problem.assemble(problem.mutate(design, rng)).signature() != parent


def test_problem_params_are_checked():
    with pytest.raises(
        ValueError, match="^problem_params.morph_mutation_prob: Input should be less than or equal to 1$"
    ):
        make_problem("rem3d", {"morph_mutation_prob": 1.5})
    with pytest.raises(ValueError, match="^problem_params.force_change: Input should be a valid boolean$"):
        make_problem("rem3d", {"force_change": "yes"})
    with pytest.raises(
        ValueError,
        match="^problem_params.force_change: needs morph_mutation_prob above 0, otherwise no child ever changes$",
    ):
        make_problem("rem3d", {"morph_mutation_prob": 0.0})
    with pytest.raises(ValueError, match="^problem_params.gravity: unknown field$"):
        make_problem("rem3d", {"gravity": -9.81})
