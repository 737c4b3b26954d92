"""Evogym's design space: validation messages, sampling, mutation rules, complexity (no simulation)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from evogym import get_full_connectivity, hashable, is_connected, sample_robot

from coopt.envs.base import InvalidDesign
from coopt.envs.evogym.design import mutate_body, sample_body
from coopt.envs.evogym.problem import EvogymProblem
from coopt.envs.registry import make_problem

PROBLEM = EvogymProblem()
WALKER = [[0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [2, 1, 1, 1, 2], [4, 0, 0, 0, 4], [4, 0, 0, 0, 4]]


@pytest.mark.parametrize(
    "design, message",
    [
        ({"body": [[3] * 5] * 4}, "must be 5x5"),
        ({"body": [[3] * 5] * 4 + [[3] * 4]}, "must be 5x5"),
        ({"body": [[3] * 5] * 4 + [[3, 3, 3, 3, 7]]}, r"body\[4\]\[4\] is 7; voxel types are 0 empty"),
        ({"body": [[3] * 5] * 4 + [[3, 3, 3, 3, 1.0]]}, r"body\[4\]\[4\] is 1.0"),
        ({"body": [[3] * 5] * 4 + [[3, 3, 3, 3, True]]}, r"body\[4\]\[4\] is True"),
        ({"body": [[0] * 5] * 5}, "body has no voxels"),
        ({"body": [[3, 0, 0, 0, 3]] + [[0] * 5] * 4}, "body is not connected"),
        ({"body": [[1] * 5] * 5}, r"body has no actuator \(voxel type 3 or 4\)"),
        ({"body": WALKER, "colour": "red"}, "single key 'body'"),
        ([[3] * 5] * 5, "must be a mapping"),
        ({"body": "33333"}, "list of rows"),
    ],
)
def test_a_bad_body_is_rejected_naming_the_rule(design, message):
    with pytest.raises(InvalidDesign, match=message):
        PROBLEM.validate(design)
    assert not PROBLEM.is_valid(design)
    with pytest.raises(InvalidDesign, match=message):
        PROBLEM.make_env(design)


def test_sampled_bodies_are_valid_5x5_and_follow_the_seed():
    designs = [PROBLEM.sample_design(np.random.default_rng(s)) for s in range(40)]
    for design in designs:
        PROBLEM.validate(design)
    assert designs[3] == PROBLEM.sample_design(np.random.default_rng(3))
    assert len({PROBLEM.design_key(d) for d in designs}) == 40


def frequencies(bodies) -> np.ndarray:
    """The share of each voxel type (0..4) over all the bodies' voxels."""
    voxels = np.concatenate([np.asarray(b, dtype=int).ravel() for b in bodies])
    return np.bincount(voxels, minlength=5) / voxels.size


@pytest.fixture(scope="module")
def evogyms_own_bodies():
    """1,000 bodies from evogym's own sample_robot, which draws with Python's global random."""
    state = random.getstate()
    random.seed(0)
    try:
        return [sample_robot((5, 5))[0] for _ in range(1000)]
    finally:
        random.setstate(state)


def test_sampled_bodies_have_evogyms_voxel_frequencies(evogyms_own_bodies):
    # The study samples with evogym's sample_robot: pd = [0.6, 0.2, 0.2, 0.2, 0.2], normalised by draw()
    # (other_repos/evogym/evogym/utils.py:106-108, 80), then rejects invalid bodies (utils.py:115).
    # Accepted bodies are about a third empty (0.6 / 1.4 before the rejection).
    ours = frequencies(sample_body(np.random.default_rng(s)) for s in range(1000))
    theirs = frequencies(evogyms_own_bodies)
    np.testing.assert_allclose(ours, theirs, atol=0.03)
    assert 0.30 < theirs[0] < 0.37


def test_mutation_draws_new_voxels_from_evogyms_distribution(evogyms_own_bodies):
    # The GA's mutate redraws a voxel from the same pd (examples/utils/algo_utils.py:37-38, 47), so
    # redrawing every voxel once and keeping the valid children is sample_robot's distribution again.
    rng = np.random.default_rng(4)
    children = []
    while len(children) < 1000:
        child = mutate_body(np.full((5, 5), 3), rng, rate=1.0, attempts=1)
        if child is not None:
            children.append(child)
    np.testing.assert_allclose(frequencies(children), frequencies(evogyms_own_bodies), atol=0.03)


def test_mutation_redraws_each_voxel_with_probability_rate():
    rng = np.random.default_rng(0)
    parent = np.full((5, 5), 3)
    changed = [np.sum(mutate_body(parent, rng, rate=0.1, attempts=1) != parent) for _ in range(500)]
    # one attempt: a redraw keeps type 3 with probability 0.2 / 1.4, so 25 x 0.1 x (1 - 1/7) = 2.14 voxels
    # change (a little more among the children that come out valid, since the full body rarely breaks)
    assert 1.9 < np.mean(changed) < 2.4
    assert mutate_body(parent, rng, rate=1e-12, attempts=50).tolist() == parent.tolist()


def test_mutation_gives_up_after_its_attempts_and_mutate_then_starts_again():
    rng = np.random.default_rng(1)
    no_actuator = np.full((5, 5), 1)
    assert mutate_body(no_actuator, rng, rate=1e-12, attempts=50) is None
    sparse = {"body": [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 3, 0, 0], [0, 0, 3, 0, 0], [0, 0, 0, 0, 0]]}
    outcomes = [PROBLEM.try_mutate(sparse, rng) for _ in range(100)]
    assert any(o is None for o in outcomes) and any(o is not None for o in outcomes)
    assert all(PROBLEM.is_valid(PROBLEM.mutate(sparse, rng)) for _ in range(20))
    same_seed = [PROBLEM.mutate({"body": WALKER}, np.random.default_rng(5)) for _ in range(2)]
    assert same_seed[0] == same_seed[1]


def test_every_valid_mutation_is_connected_with_an_actuator():
    rng = np.random.default_rng(2)
    body = sample_body(rng)
    children = [mutate_body(body, rng, rate=0.1, attempts=50) for _ in range(200)]
    valid = [c for c in children if c is not None]
    assert len(valid) > 100
    assert all(is_connected(c) and np.isin(c, (3, 4)).any() for c in valid)


def test_complexity_counts_actuators_voxels_and_connections():
    complexity = PROBLEM.complexity({"body": WALKER})
    assert complexity.value == 9
    # side-by-side pairs: 4 + 4 within rows 1 and 2; 5 + 2 + 2 between rows 1-2, 2-3, 3-4
    assert complexity.detail == {"voxels": 14, "connections": 17}
    assert get_full_connectivity(np.array(WALKER)).shape == (2, 17)


def test_design_key_is_evogyms_hash():
    assert PROBLEM.design_key({"body": WALKER}) == hashable(np.array(WALKER)) == "0000033333211124000440004"


def test_problem_params_are_checked_by_name():
    with pytest.raises(ValueError, match="^problem_params.mutation_rate: Input should be less than or equal to 1$"):
        make_problem("evogym", {"mutation_rate": 1.5})
    with pytest.raises(
        ValueError, match="^problem_params.mutation_attempts: Input should be greater than or equal to 1$"
    ):
        make_problem("evogym", {"mutation_attempts": 0})
    with pytest.raises(ValueError, match="^problem_params.gravity: unknown field$"):
        make_problem("evogym", {"gravity": 9.8})
