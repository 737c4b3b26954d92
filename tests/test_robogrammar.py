"""RoboGrammar's grammar, derivations and robots: every rule, known designs, clear errors."""

from __future__ import annotations

from importlib import resources
from itertools import permutations

import numpy as np
import pytest

from coopt.envs.base import InvalidDesign
from coopt.envs.registry import make_problem
from coopt.envs.robogrammar import designs
from coopt.envs.robogrammar.dot import DotError, parse_dot
from coopt.envs.robogrammar.geometry import quat_from_axis_angle
from coopt.envs.robogrammar.grammar import Grammar, shipped_grammar
from coopt.envs.robogrammar.graph import GrammarError
from coopt.envs.robogrammar.problem import MIN_RULES, RoboGrammarProblem
from coopt.envs.robogrammar.rewrite import find_matches

LEGS = ["make_robot", "make_body_with_legs"]  # a body with a mirrored limb mount, one limb link, one limb


@pytest.fixture(scope="module")
def problem() -> RoboGrammarProblem:
    return RoboGrammarProblem()


def labels(graph):
    return [n.attrs.label for n in graph.nodes]


def edges_labelled(graph, label):
    return [e for e in graph.edges if e.attrs.label == label]


def typed_edge(before, after):
    """The joint edge a joint rule produced (the one new terminal edge)."""
    new = [e.attrs for e in after.edges if e.attrs.joint_type]
    old = [e.attrs for e in before.edges if e.attrs.joint_type]
    (edge,) = [a for a in new if new.count(a) > old.count(a)]
    return edge


def node_named(graph, name):
    return [n.attrs for n in graph.nodes if n.name == name and n.attrs.shape]


def rotation(axis, degrees):
    return pytest.approx(quat_from_axis_angle(axis, degrees))


BODY_JOINTS = {
    "make_fixed_body_joint": ("fixed", None),
    "make_roll_body_joint": ("hinge", (1.0, 0.0, 0.0)),
    "make_swing_body_joint": ("hinge", (0.0, 1.0, 0.0)),
    "make_lift_body_joint": ("hinge", (0.0, 0.0, 1.0)),
}
LIMB_JOINTS = {  # rule: (joint axis, rotation axis, degrees)
    "make_left_roll_limb_joint": ((1.0, 0.0, 0.0), (0, 1, 0), -90),
    "make_right_roll_limb_joint": ((1.0, 0.0, 0.0), (0, 1, 0), 90),
    "make_swing_limb_joint": ((0.0, 1.0, 0.0), (0, 0, 1), 0),
    "make_acute_lift_limb_joint": ((0.0, 0.0, 1.0), (0, 0, 1), 120),
    "make_obtuse_lift_limb_joint": ((0.0, 0.0, 1.0), (0, 0, 1), 60),
    "make_backwards_lift_limb_joint": ((0.0, 0.0, 1.0), (0, 0, 1), -60),
}


def test_the_shipped_grammar_has_the_twenty_rules_in_file_order():
    grammar = shipped_grammar()
    assert len(grammar.rule_names) == 20
    assert grammar.rule_names[:3] == ["make_robot", "append_body", "make_body_with_legs"]
    assert grammar.rule_names[-1] == "make_backwards_lift_limb_joint"
    assert grammar.applicable(grammar.start().graph) == ["make_robot"]


def test_grammar_and_its_licence_ship_as_package_data():
    folder = resources.files("coopt.envs.robogrammar")
    assert "digraph make_robot" in folder.joinpath("grammar_apr30.dot").read_text()
    assert "MIT License" in folder.joinpath("LICENSE.RoboGrammar.txt").read_text()


def test_structural_rules_rewrite_as_the_grammar_says():
    g = shipped_grammar()
    start = g.start()
    robot = g.step(start, "make_robot").graph
    assert labels(robot) == ["head", "body", "tail"] and len(edges_labelled(robot, "body_joint")) == 2
    longer = g.step(g.derive(["make_robot"]), "append_body").graph
    assert labels(longer).count("body") == 2 and len(edges_labelled(longer, "body_joint")) == 3

    legs = g.derive(LEGS).graph
    (body,) = node_named(legs, "body")
    assert (body.length, body.radius, body.density, body.label) == (0.15, 0.045, 3.0, "")
    (mount,) = node_named(legs, "limb_mount")
    assert (mount.length, mount.radius) == (0.1, 0.025)
    mounts = [e.attrs for e in legs.edges if legs.nodes[e.head].name == "limb_mount"]
    assert [m.mirror for m in mounts] == [False, True]  # one mount node, two mirrored attachments
    assert all(m.joint_type == "fixed" and m.offset == 0.5 for m in mounts)
    assert len(edges_labelled(legs, "limb_joint")) == 1

    assert labels(g.step(g.derive(["make_robot"]), "make_body_without_legs").graph).count("body") == 0
    assert labels(g.step(g.derive(LEGS), "append_limb_link").graph).count("limb_link") == 2
    assert "limb" not in labels(g.step(g.derive(LEGS), "end_limb").graph)
    assert "tail" not in labels(g.step(g.derive(["make_robot"]), "end_tail").graph)
    headless = g.step(g.derive(["make_robot"]), "end_head").graph
    assert "head" not in labels(headless) and len(headless.edges) == 1
    for rule, length in (("make_normal_limb_link", 0.1), ("make_long_limb_link", 0.15)):
        (link,) = node_named(g.step(g.derive(LEGS), rule).graph, "limb_link")
        assert (link.length, link.radius) == (length, 0.025)


@pytest.mark.parametrize("rule", sorted(BODY_JOINTS))
def test_body_joint_rules_type_the_first_body_joint(rule):
    g = shipped_grammar()
    before = g.derive(["make_robot"])
    after = g.step(before, rule).graph
    edge = typed_edge(before.graph, after)
    kind, axis = BODY_JOINTS[rule]
    assert edge.joint_type == kind and edge.label == ""
    if axis:
        assert edge.axis == axis
    assert len(edges_labelled(after, "body_joint")) == 1


@pytest.mark.parametrize("rule", sorted(LIMB_JOINTS))
def test_limb_joint_rules_type_the_limb_joint(rule):
    g = shipped_grammar()
    before = g.derive(LEGS)
    edge = typed_edge(before.graph, g.step(before, rule).graph)
    axis, rotation_axis, degrees = LIMB_JOINTS[rule]
    assert edge.joint_type == "hinge" and edge.axis == axis
    assert edge.rotation == rotation(rotation_axis, degrees)


def test_a_rule_applies_at_its_first_match_only():
    g = shipped_grammar()
    graph = g.derive(["make_robot", "make_swing_body_joint"]).graph
    # the first body_joint edge (head -> body) got the swing joint; body -> tail is still a nonterminal
    (typed,) = [e for e in graph.edges if e.attrs.joint_type]
    assert graph.nodes[typed.tail].name == "head"
    assert edges_labelled(graph, "body_joint")[0].tail != typed.tail


DANGLING = """
digraph grow { subgraph L { r [require_label="robot"]; }
               subgraph R { a [label="a"]; b [label="b"]; c [label="c"]; a -> b; b -> c; } }
digraph drop_b { subgraph L { p [require_label="a"]; x [require_label="b"]; p -> x; } subgraph R { p [label="a"]; } }
digraph drop_c { subgraph L { y [require_label="b"]; z [require_label="c"]; y -> z; } subgraph R { y [label="b"]; } }
"""


def test_a_rule_may_not_remove_a_node_that_other_edges_still_touch():
    g = Grammar.from_dot(DANGLING)
    chain = g.derive(["grow"])
    assert g.applicable(chain.graph) == ["drop_c"]  # dropping b would leave b -> c dangling
    assert g.applicable(g.step(chain, "drop_c").graph) == ["drop_b"]
    assert labels(g.derive(["grow", "drop_c", "drop_b"]).graph) == ["a"]


def brute_force_matches(pattern, target):
    """Every injective mapping, in lexicographic order, that respects labels and edges."""

    def has_edge(tail, head, label):
        return any(e.tail == tail and e.head == head and (not label or e.attrs.label == label) for e in target.edges)

    for mapping in permutations(range(len(target.nodes)), len(pattern.nodes)):
        if all(
            not n.attrs.require_label or target.nodes[j].attrs.label == n.attrs.require_label
            for n, j in zip(pattern.nodes, mapping)
        ) and all(has_edge(mapping[e.tail], mapping[e.head], e.attrs.require_label) for e in pattern.edges):
            yield mapping


def test_matches_are_all_embeddings_in_lexicographic_order():
    g = shipped_grammar()
    total = 0
    for rules in (LEGS, designs.QUADRUPED[:8], designs.SNAKE[:9], designs.INSECT[:10]):
        target = g.derive(rules).graph
        for rule in g.rules.values():
            found = [m.nodes for m in find_matches(rule.lhs, target)]
            assert found == list(brute_force_matches(rule.lhs, target)), (rules, rule.name)
            total += len(found)
    assert total > 60  # many rules match in several places: the order is really tested


def test_a_signature_is_what_equal_keys_share_and_is_known_before_the_rewrite():
    # a design search builds a state's key only where a tree node shares its signature, and asks the
    # signature after each rule without rewriting: both must hold or it would miss states it knows
    g = shipped_grammar()
    rng = np.random.default_rng(0)
    by_key: dict[str, set] = {}
    steps = 0
    for _ in range(60):
        derivation = g.start()
        while (choices := g.applicable(derivation.graph)) and len(derivation.rules) < 40:
            for name in choices:
                child = g.step(derivation, name)
                assert g.signature_after(derivation, name) == child.signature, (derivation.rules, name)
                by_key.setdefault(child.key, set()).add(child.signature)
                steps += 1
            derivation = g.step(derivation, choices[int(rng.integers(len(choices)))])
    assert all(len(signatures) == 1 for signatures in by_key.values())
    assert steps > 2000 and len(by_key) < steps  # many rewrites, and transpositions among them


def test_a_snake_derives_five_segments_on_four_swing_hinges(problem):
    robot = problem.robot({"rules": designs.SNAKE})
    assert [link.name for link in robot.links] == [f"{i}:body" for i in range(5)]
    assert [link.joint_type for link in robot.links] == ["free"] + ["hinge"] * 4
    assert all(link.joint_axis == (0.0, 1.0, 0.0) for link in robot.links[1:])
    # body segments share the mass of one: 0.15 x 3 = 0.45 kg
    assert sum(link.mass for link in robot.links) == pytest.approx(0.45)
    assert problem.complexity({"rules": designs.SNAKE}).value == 4


def test_an_insect_derives_three_segments_and_six_mirrored_two_link_legs(problem):
    design = {"rules": designs.INSECT}
    robot = problem.robot(design)
    names = [link.name.split(":")[1] for link in robot.links]
    assert (names.count("body"), names.count("limb_mount"), names.count("limb_link")) == (3, 6, 12)
    assert [link.joint_type for link in robot.links].count("hinge") == 12
    assert problem.complexity(design).value == 12 and problem.complexity(design).detail == {"links": 21}
    # each leg link has a mirror image across the body's plane (z -> -z)
    legs = [i for i, n in enumerate(names) if n != "body"]
    points = {tuple(np.round(robot.positions[i], 9)) for i in legs}
    assert all((x, y, -z) in points for x, y, z in points)
    assert all(link.mass == pytest.approx(0.15) for link in robot.links if link.name.endswith(":body"))


@pytest.mark.parametrize(
    "rules, message",
    [
        (["make_robot", "fly"], "unknown rule 'fly' at position 1"),
        (["make_robot", "make_robot"], "rule 'make_robot' at position 1 has no applicable match"),
        (["make_robot", "end_head"], "nonterminals left: tail, body, body->tail"),
        (designs.SNAKE * 3, "more than max_rules = 40"),
        (["make_robot", 3], "every rule must be a rule name"),
    ],
)
def test_invalid_rule_sequences_name_the_rule(problem, rules, message):
    with pytest.raises(InvalidDesign, match=message):
        problem.validate({"rules": rules})


def test_a_self_colliding_design_names_the_colliding_links(problem):
    folded = (
        ["make_robot", "append_body", "append_body"]
        + ["make_body_with_legs"] * 3
        + ["append_limb_link"] * 3
        + ["end_limb"] * 3
        + ["make_normal_limb_link"] * 6
        + ["end_head", "end_tail"]
        + ["make_roll_body_joint"] * 2
        + ["make_swing_limb_joint", "make_acute_lift_limb_joint"] * 3
    )
    with pytest.raises(InvalidDesign, match=r"self-collides.*links 15:limb_link and 16:limb_link overlap by 50\.0 mm"):
        problem.validate({"rules": folded})
    assert problem.complexity({"rules": folded}).value == 14  # still a robot; it just cannot be built


def test_the_design_json_carries_the_derived_graph_and_is_checked(problem):
    derivation = problem.grammar.derive(designs.SNAKE)
    design = problem.design_of(derivation)
    assert design["rules"] == designs.SNAKE and len(design["graph"]["nodes"]) == 5
    problem.validate(design)
    other = problem.design_of(problem.grammar.derive(designs.QUADRUPED))
    with pytest.raises(InvalidDesign, match="graph: does not match"):
        problem.validate({"rules": designs.SNAKE, "graph": other["graph"]})
    with pytest.raises(InvalidDesign, match="unknown keys"):
        problem.validate({"rules": designs.SNAKE, "legs": 6})


def test_random_designs_and_mutants_are_valid_and_reproducible(problem):
    first = [problem.sample_design(np.random.default_rng(5)) for _ in range(2)]
    assert first[0] == first[1]
    rng = np.random.default_rng(6)
    parent = {"rules": designs.QUADRUPED}
    for _ in range(5):
        child = problem.mutate(parent, rng)
        problem.validate(child)
        assert child["rules"] != parent["rules"] and len(child["rules"]) <= problem.params.max_rules


def test_the_shortest_complete_robot_takes_min_rules_rules(problem):
    """Breadth-first over every rule sequence: none shorter than MIN_RULES derives a valid robot, so
    max_rules below it is refused at the door rather than by a search that can never find a design."""
    frontier = [problem.start()]
    for depth in range(1, MIN_RULES + 1):
        frontier = [problem.step(d, rule) for d in frontier for rule in problem.grammar.applicable(d.graph)]
        valid = [d for d in frontier if d.complete and problem.is_valid(problem.design_of(d))]
        assert bool(valid) == (depth == MIN_RULES)
    assert make_problem("robogrammar", {"max_rules": MIN_RULES}).sample_design(np.random.default_rng(0))


def test_problem_params_are_checked():
    with pytest.raises(ValueError, match="max_rules"):
        make_problem("robogrammar", {"max_rules": MIN_RULES - 1})
    with pytest.raises(ValueError, match="above_bound"):
        make_problem("robogrammar", {"above_bound": "clip"})
    with pytest.raises(ValueError, match="wings"):
        make_problem("robogrammar", {"wings": 2})


def test_rule_files_with_errors_are_rejected_with_the_reason():
    with pytest.raises(DotError, match="line 2"):
        parse_dot("digraph r {\n  a -- b;\n}")
    with pytest.raises(DotError, match="'node' statements are not supported"):
        parse_dot("digraph r { node [shape=capsule]; }")
    with pytest.raises(GrammarError, match='subgraphs named "L" and "R"'):
        Grammar.from_dot("digraph r { subgraph L { a; } }")
    with pytest.raises(GrammarError, match="unknown node attribute 'wheels'"):
        Grammar.from_dot('digraph r { subgraph L { a [require_label="x"]; } subgraph R { a [wheels=2]; } }')
    with pytest.raises(GrammarError, match="axis_angle needs 4 numbers"):
        Grammar.from_dot('digraph r { subgraph L { a -> b; } subgraph R { a -> b [axis_angle="0 1 0"]; } }')
