"""The gym-rem 2D problem: design space, geometry, episode, determinism, failures."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.base import InvalidDesign
from envs.rem2d import Rem2DProblem
from envs.rem2d.controller import joint_targets
from envs.module_tree import count_modules
from envs.rem2d.design import MAX_DEPTH, MAX_MODULES, SAMPLE_MODULES, iter_modules
from envs.rem2d.episode import CHECK_INTERVAL, instability, run_episode
from envs.rem2d.geometry import layout, spawn_offset
from envs.rem2d.terrain import TERRAIN_HEIGHT, TERRAIN_POINTS, TERRAIN_STARTPAD, make_terrain
from envs.rem2d.world import DT, GROUND_MARGIN, JOINT_LIMIT

REPO = Path(__file__).resolve().parents[1]
PROBLEM = Rem2DProblem()
seeds = st.integers(min_value=0, max_value=2**32 - 1)


def rect(width: float = 0.8, height: float = 0.6, **children: dict) -> dict:
    return {"shape": "rectangle", "width": width, "height": height, "children": children}


def circle(radius: float = 0.3, **children: dict) -> dict:
    return {"shape": "circle", "radius": radius, "children": children}


def chain(n_modules: int) -> dict:
    """Rectangles stacked on each other, a circle on top: depth n_modules - 1."""
    design = circle()
    for _ in range(n_modules - 1):
        design = rect(top=design)
    return design


def bush(depth: int) -> dict:
    """Every site filled down to ``depth``: (3 ** (depth + 1) - 1) / 2 modules."""
    if depth == 0:
        return circle()
    return rect(left=bush(depth - 1), right=bush(depth - 1), top=bush(depth - 1))


# A three-module upright chain: every joint starts at angle 0, a target of 0 holds it.
TOWER = rect(top=rect(top=circle()))
# A sinusoid gait for TOWER found by random search; it moves the root by about 1.8 m.
TOWER_GAIT = np.array([0.56, 0.39, 0.79, 0.61, 0.86, 0.73, 0.6, 0.29])


# -- episodes ---------------------------------------------------------------


def test_episode_is_deterministic_and_independent_of_history():
    first = PROBLEM.episode(TOWER, TOWER_GAIT, 200, seed=0)
    PROBLEM.episode(rect(left=circle(), right=circle()), np.full(8, 0.3), 100, seed=1)
    again = PROBLEM.episode(TOWER, TOWER_GAIT, 200, seed=5)
    assert again == first


def test_episode_is_identical_in_another_process():
    code = (
        "import numpy as np, json, sys\n"
        "from envs.rem2d import Rem2DProblem\n"
        "design, params = json.loads(sys.argv[1])\n"
        "print(Rem2DProblem().episode(design, np.array(params), 200, 0).fitness.hex())\n"
    )
    blob = json.dumps([TOWER, TOWER_GAIT.tolist()])
    out = subprocess.run([sys.executable, "-c", code, blob], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == PROBLEM.episode(TOWER, TOWER_GAIT, 200, 0).fitness.hex()


def test_zero_amplitude_barely_moves_and_a_gait_moves():
    """Amplitude 0 and offset 0 hold TOWER's spawn pose whatever frequency and phase."""
    params = np.random.default_rng(1).uniform(0, 1, 8)
    params[0::4] = params[1::4] = 0.0
    still = PROBLEM.episode(TOWER, params, 424, 0)
    assert abs(still.fitness) < 0.05
    walking = PROBLEM.episode(TOWER, TOWER_GAIT, 424, 0)
    assert abs(walking.fitness) > 0.5
    assert (walking.steps, walking.physics_steps, walking.failed) == (424, 424, False)


def test_design_without_joints_has_no_params_and_stays_put():
    lone = circle(0.4)
    assert PROBLEM.n_params(lone) == 0
    result = PROBLEM.episode(lone, np.zeros(0), 100, 0)
    assert result.steps == 100 and abs(result.fitness) < 1e-3


def test_motor_drives_joint_to_target():
    """Sign check for pymunk's motor rate: a constant target is reached."""
    design = rect(top=rect())
    world = PROBLEM.build_world(design)
    target = 0.25 * math.pi
    run_episode(world, np.full((150, 1), target), PROBLEM.motor_gain)
    root, child = world.bodies
    assert child.angle - root.angle == pytest.approx(target, abs=0.05)


def test_targets_follow_the_reference_mapping():
    params = np.array([0.5, 0.25, 0.5, 1.0])  # amplitude 0.5, offset pi/4, frequency 0.05, phase 1
    targets = joint_targets(params, np.zeros(1), 3, JOINT_LIMIT)
    expected = [0.5 * math.sin(0.05 * k + 1.0) + math.pi / 4 for k in (1, 2, 3)]
    assert targets[:, 0] == pytest.approx(expected)
    assert joint_targets(np.array([1.0, 1.0, 0.0, 0.0]), np.zeros(1), 2, JOINT_LIMIT).max() == JOINT_LIMIT


def test_only_first_eight_joints_are_controlled():
    design = bush(2)
    assert PROBLEM.n_params(design) == 32
    rest = np.arange(12) / 100
    targets = joint_targets(np.zeros(32), rest, 4, JOINT_LIMIT)
    assert (targets[:, :8] == 0).all() and (targets[:, 8:] == rest[8:]).all()


def test_fast_loop_matches_public_pymunk_api():
    """The episode's direct Chipmunk calls give exactly what pymunk's properties give."""
    steps = CHECK_INTERVAL - 1
    design = rect(left=circle(), top=rect(right=circle()))
    params = np.random.default_rng(3).uniform(0, 1, PROBLEM.n_params(design))
    fast = PROBLEM.build_world(design)
    run_episode(fast, joint_targets(params, fast.rest_angles, steps, JOINT_LIMIT), PROBLEM.motor_gain)
    slow = PROBLEM.build_world(design)
    targets = joint_targets(params, slow.rest_angles, steps, JOINT_LIMIT)
    for row in targets:
        for j, (motor, parent) in enumerate(zip(slow.motors, slow.parents)):
            motor.rate = PROBLEM.motor_gain * (slow.bodies[j + 1].angle - slow.bodies[parent].angle - row[j])
        slow.space.step(DT)
    assert [tuple(b.position) for b in fast.bodies] == [tuple(b.position) for b in slow.bodies]


def test_ground_is_present_wherever_the_robot_goes():
    world = PROBLEM.build_world(TOWER)
    run_episode(world, joint_targets(TOWER_GAIT, world.rest_angles, 424, JOINT_LIMIT), PROBLEM.motor_gain)
    covered = [s for s in world.space.shapes if s.body is world.space.static_body]
    low, high = min(s.a.x for s in covered), max(s.b.x for s in covered)
    xs = [body.position.x for body in world.bodies]
    assert low <= min(xs) - GROUND_MARGIN and max(xs) + GROUND_MARGIN <= high


def test_ground_window_gives_the_full_terrain_result(monkeypatch):
    gait = PROBLEM.episode(TOWER, TOWER_GAIT, 424, 0)
    monkeypatch.setattr("envs.rem2d.world.GROUND_MARGIN", 1000.0)  # the whole terrain at spawn
    assert PROBLEM.episode(TOWER, TOWER_GAIT, 424, 0) == gait


def test_body_states_follow_module_order():
    world = PROBLEM.build_world(rect(left=circle(), top=rect(right=circle())))
    states = world.body_states()
    assert states[:, :2].tolist() == [list(body.position) for body in world.bodies]


def test_params_are_checked():
    with pytest.raises(ValueError, match="shape"):
        PROBLEM.episode(TOWER, np.zeros(4), 10, 0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        PROBLEM.episode(TOWER, np.full(8, 1.5), 10, 0)


# -- instability ------------------------------------------------------------


def test_absurd_motor_blows_up_and_is_flagged():
    problem = Rem2DProblem(motor_gain=1e30, max_motor_torque=1e30)
    result = problem.episode(TOWER, np.full(8, 0.7), 424, 0)
    assert result.failed and result.fitness == Rem2DProblem.failure_fitness
    assert result.steps < 424 and result.steps == result.physics_steps
    assert "runaway" in result.reason


def test_instability_detects_nan_inf_and_runaway():
    fine = np.array([[5.0, 7.0, 1.0, -2.0, 3.0]] * 3)
    assert instability(fine) is None
    for column, value in [(0, math.nan), (3, math.inf), (4, -math.nan)]:
        broken = fine.copy()
        broken[1, column] = value
        assert "NaN or infinite" in instability(broken)
    fast = fine.copy()
    fast[2, 2] = 5e3
    assert "module 2 x velocity" in instability(fast)
    far = fine.copy()
    far[0, 1] = -2e4
    assert "module 0 y position" in instability(far)


# -- design space -----------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_sampled_designs_are_valid(seed):
    rng = np.random.default_rng(seed)
    design = PROBLEM.sample_design(rng)
    PROBLEM.validate(design)
    assert SAMPLE_MODULES[0] <= count_modules(design) <= SAMPLE_MODULES[1]
    assert json.loads(json.dumps(design)) == design


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_mutation_keeps_designs_valid_and_never_touches_its_input(seed):
    rng = np.random.default_rng(seed)
    parent = PROBLEM.sample_design(rng)
    before = copy.deepcopy(parent)
    child = PROBLEM.mutate(parent, rng)
    assert parent == before
    assert child != parent
    PROBLEM.validate(child)


@settings(max_examples=15, deadline=None)
@given(seeds)
def test_heavy_mutation_respects_size_and_depth_limits(seed):
    problem = Rem2DProblem(morph_mutation_prob=1.0, param_mutation_prob=1.0, mutation_sigma=1.0)
    rng = np.random.default_rng(seed)
    design = problem.sample_design(rng)
    for _ in range(30):
        design = problem.mutate(design, rng)
        problem.validate(design)
        assert count_modules(design) <= MAX_MODULES
        assert max(visit.depth for visit in iter_modules(design)) <= MAX_DEPTH


def test_upstream_rates_without_force_change_mostly_return_the_parent():
    problem = Rem2DProblem(force_change=False)
    rng = np.random.default_rng(0)
    parent = chain(5)
    unchanged = sum(problem.mutate(parent, rng) == parent for _ in range(50))
    assert unchanged > 35


@pytest.mark.parametrize(
    ("design", "message"),
    [
        ({"shape": "triangle", "children": {}}, "unknown shape 'triangle'"),
        (rect(width=1.2), "size out of range: root width = 1.2"),
        (rect(top=circle(radius=0.1)), "size out of range: root.top radius"),
        (rect(height=math.nan), "size out of range: root height"),
        (rect(left=bush(3)), "too many modules"),
        (chain(MAX_DEPTH + 2), "too deep"),
        ({**rect(), "children": {"bottom": circle()}}, "bad site name 'bottom' at root"),
        ([1, 2], "malformed design: root is a list"),
        ({"shape": "circle", "children": {}}, "lacks ['radius']"),
        ({**circle(), "colour": "red"}, "unknown keys ['colour']"),
        (rect(width="wide"), "root width is 'wide', not a number"),
        ({**rect(), "children": [circle()]}, "children is a list"),
        (rect(left=rect(right="x")), "malformed design: root.left.right is a str"),
    ],
)
def test_validate_names_the_problem(design, message):
    with pytest.raises(InvalidDesign) as error:
        PROBLEM.validate(design)
    assert message in str(error.value)
    assert not PROBLEM.is_valid(design)


def test_limits_themselves_are_valid():
    PROBLEM.validate(chain(MAX_DEPTH + 1))
    assert count_modules(bush(3)) == MAX_MODULES
    PROBLEM.validate(bush(3))


def test_complexity_counts():
    design = rect(left=circle(), right=rect(top=circle()), top=circle())
    complexity = PROBLEM.complexity(design)
    assert complexity.value == 4 and complexity.detail == {"modules": 5, "joints": 4}
    assert PROBLEM.n_params(design) == 16
    assert PROBLEM.complexity(bush(2)).detail == {"modules": 13, "joints": 12}
    assert PROBLEM.complexity(bush(2)).value == 8
    assert PROBLEM.complexity(circle()).detail == {"modules": 1, "joints": 0}


def test_visit_order_is_depth_first_left_right_top():
    design = rect(top=circle(0.5), left=rect(right=circle(0.25)), right=circle(0.4))
    sites = [(visit.parent, visit.site) for visit in iter_modules(design)]
    assert sites == [(-1, None), (0, "left"), (1, "right"), (0, "right"), (0, "top")]


# -- geometry and terrain ---------------------------------------------------


def test_children_hang_from_their_parent_site():
    design = rect(left=circle(right=rect()), right=rect(top=circle()), top=circle(left=circle()))
    world = PROBLEM.build_world(design)
    for placement, child in zip(layout(design)[1:], world.bodies[1:]):
        parent = world.bodies[placement.parent]
        a = parent.local_to_world(placement.anchor_parent)
        b = child.local_to_world(placement.anchor_child)
        assert a.get_distance(b) < 1e-9
        assert child.angle - parent.angle == placement.rest_angle


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_robots_spawn_above_the_ground(seed):
    design = PROBLEM.sample_design(np.random.default_rng(seed))
    placements = layout(design)
    x0, y0 = spawn_offset(placements, PROBLEM.terrain)
    assert (x0, y0) == (5.0, max(y0, TERRAIN_HEIGHT + 2))
    for placement in placements:
        half_x, half_y = placement.half_extents()
        x, y = x0 + placement.position[0], y0 + placement.position[1]
        ground = PROBLEM.terrain.max_height(x - half_x, x + half_x)
        assert ground is None or y - half_y > ground


def test_terrain_is_fixed_flat_at_the_start_and_rough_later():
    terrain = make_terrain(0)
    assert terrain == make_terrain(0) != make_terrain(1)
    assert len(terrain.heights) == TERRAIN_POINTS
    assert set(terrain.heights[: TERRAIN_STARTPAD + 1]) == {TERRAIN_HEIGHT}
    steps = np.abs(np.diff(terrain.heights))
    assert steps[150:].mean() > 3 * steps[25:75].mean()


# -- problem parameters -----------------------------------------------------


def test_problem_parameters_are_checked():
    with pytest.raises(TypeError, match="iterations_per_step"):
        Rem2DProblem(iterations_per_step=10)
    with pytest.raises(ValueError, match="solver_iterations"):
        Rem2DProblem(solver_iterations=0)
    with pytest.raises(ValueError, match="morph_mutation_prob"):
        Rem2DProblem(morph_mutation_prob=1.5)
    with pytest.raises(ValueError, match="force_change"):
        Rem2DProblem(param_mutation_prob=0.0, morph_mutation_prob=0.0)
    with pytest.raises(TypeError, match="terrain_seed"):
        Rem2DProblem(terrain_seed=1.5)
