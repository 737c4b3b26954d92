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
from pydantic import ValidationError
from pymunk._chipmunk_cffi import lib as chipmunk

from coopt.envs.base import InvalidDesign
from coopt.envs.module_tree import count_modules
from coopt.envs.params import describe
from coopt.envs.rem2d import Rem2DProblem, native
from coopt.envs.rem2d.controller import N_PARAMS, joint_targets, waves
from coopt.envs.rem2d.design import MAX_DEPTH, MAX_MODULES, MutationRates, iter_modules, mutate_design, random_design
from coopt.envs.rem2d.episode import CHECK_INTERVAL, EXIT_X, instability, run_episode
from coopt.envs.rem2d.geometry import SPAWN, layout
from coopt.envs.rem2d.problem import ENGINES
from coopt.envs.rem2d.terrain import TERRAIN_HEIGHT, TERRAIN_POINTS, TERRAIN_STARTPAD, make_terrain
from coopt.envs.rem2d.world import DT, GROUND_MARGIN, World

REPO = Path(__file__).resolve().parents[1]
PROBLEM = Rem2DProblem()  # the default engine, box2d
PYMUNK = Rem2DProblem(engine="pymunk")  # for what is pymunk's own (its space, ground chunks, fast loop)
seeds = st.integers(min_value=0, max_value=2**32 - 1)
WAVE = {"amplitude": 0.5, "phase": 0.0, "frequency": 0.05, "offset": 0.0}


def rect(width: float = 0.8, height: float = 0.6, angle: float = math.pi / 2, **children: dict) -> dict:
    return {"shape": "rectangle", "width": width, "height": height, "angle": angle, **WAVE, "children": children}


def circle(radius: float = 0.3, angle: float = math.pi / 2) -> dict:
    return {"shape": "circle", "radius": radius, "angle": angle, **WAVE, "children": {}}


def chain(n_modules: int) -> dict:
    """Rectangles stacked on each other, a circle on top: depth n_modules - 1."""
    design = circle()
    for _ in range(n_modules - 1):
        design = rect(top=design)
    return design


def bush(depth: int) -> dict:
    """Every site filled down to ``depth``: (3 ** (depth + 1) - 1) / 2 modules."""
    if depth == 0:
        return rect()
    return rect(left=bush(depth - 1), right=bush(depth - 1), top=bush(depth - 1))


def gait(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 1, N_PARAMS)


# Heights 22 and 199 of upstream's terrain for env.seed(4), printed by the study's own code.
STUDY_TERRAIN_4 = (5.0406684850448995, 15.468517129531305)

# A three-module upright chain: every joint starts at angle 0.
TOWER = rect(top=rect(top=circle()))
# A gait for TOWER found by random search over 40 seeds; it moves the root by about 1.1 m.
TOWER_GAIT = gait(9)


# -- episodes ---------------------------------------------------------------


@pytest.mark.parametrize("engine", ENGINES)
def test_episode_is_deterministic_and_independent_of_history(engine):
    problem = Rem2DProblem(engine=engine)
    first = problem.episode(TOWER, TOWER_GAIT, 200, seed=0)
    problem.episode(rect(left=circle(), right=circle()), gait(1), 100, seed=1)
    again = problem.episode(TOWER, TOWER_GAIT, 200, seed=5)
    assert again == first


@pytest.mark.parametrize("engine", ENGINES)
def test_episode_is_identical_in_another_process(engine):
    code = (
        "import numpy as np, json, sys\n"
        "from coopt.envs.rem2d import Rem2DProblem\n"
        "design, params, engine = json.loads(sys.argv[1])\n"
        "print(Rem2DProblem(engine=engine).episode(design, np.array(params), 200, 0).fitness.hex())\n"
    )
    blob = json.dumps([TOWER, TOWER_GAIT.tolist(), engine])
    out = subprocess.run([sys.executable, "-c", code, blob], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == Rem2DProblem(engine=engine).episode(TOWER, TOWER_GAIT, 200, 0).fitness.hex()


def test_fitness_is_the_root_x_position():
    """Upstream's reward is components[0].position[0] (Modular2DEnv.py:670); the root spawns at x = 5."""
    still = np.zeros(N_PARAMS)  # amplitude 0, offset 0: TOWER holds its upright spawn pose
    result = PROBLEM.episode(TOWER, still, 424, 0)
    assert result.fitness == pytest.approx(SPAWN[0], abs=0.05)
    walking = PROBLEM.episode(TOWER, TOWER_GAIT, 424, 0)
    assert abs(walking.fitness - SPAWN[0]) > 0.5
    # charged the study's length + 1 env steps (REM2D_main.py:503-513); 424 of them simulated
    assert (walking.steps, walking.physics_steps, walking.failed) == (425, 424, False)


def test_root_behind_the_start_ends_the_episode_with_the_last_positive_x():
    """REM2D_main.py:519-526 with Modular2DEnv.py:672-674: x < 0 gives reward -99 and a break."""
    world = PYMUNK.build_world(TOWER)
    for body in world.bodies:
        body.velocity = (-100.0, 0.0)  # about 2 m per step: x 5 -> 3 -> 1 -> below 0
    rollout = run_episode(world, np.zeros((50, 2)), PROBLEM.params.motor_gain)
    assert rollout.steps <= 4 and 0.0 < rollout.fitness < 2.0 and rollout.unstable is None
    assert world.bodies[0].position.x < 0


def test_root_past_x_100_ends_with_upstreams_bonus():
    """REM2D_main.py:521-524: reward > 100 adds (length - i) / length and breaks."""
    world = PYMUNK.build_world(TOWER)
    for body in world.bodies:
        body.position = (body.position.x + 90.0, body.position.y + 50.0)  # x 95, high above the terrain's end
        body.velocity = (100.0, 0.0)
    rollout = run_episode(world, np.zeros((10, 2)), PROBLEM.params.motor_gain)
    assert rollout.steps == 3
    x = world.bodies[0].position.x
    assert rollout.fitness == pytest.approx(x + (10 - 2) / 10)


def test_a_robot_without_joints_still_takes_32_params():
    """REM2D_main.py:91: params_array has len(moduleList) * 4 = 32 entries for every design."""
    lone = rect()
    assert PROBLEM.n_params(lone) == N_PARAMS == 32
    result = PROBLEM.episode(lone, gait(2), 100, 0)
    assert (result.steps, result.physics_steps) == (101, 100) and result.fitness == pytest.approx(SPAWN[0], abs=0.01)


@pytest.mark.parametrize("engine", ENGINES)
def test_motor_drives_joint_to_target(engine):
    """Sign check for each engine's motor: a constant target is reached."""
    design = rect(top=rect())
    world = Rem2DProblem(engine=engine).build_world(design)
    target = 0.25 * math.pi
    run_episode(world, np.full((150, 1), target), PROBLEM.params.motor_gain)
    root, child = world.bodies
    assert child.angle - root.angle == pytest.approx(target, abs=0.05)


def test_targets_follow_the_reference_mapping_unclipped():
    """m_controller.py:16-22 (state += frequency, then the sinusoid); REM2D_main.py:107-110 scales."""
    params = np.zeros(N_PARAMS)
    params[4:8] = [0.5, 0.25, 0.5, 1.0]  # row 1: amplitude 0.5, offset pi/4, frequency 0.05, phase 1
    params[8:12] = [1.0, 1.0, 0.0, 1.0]  # row 2: sin(1) + pi, beyond the joint limit, not clipped
    targets = joint_targets(waves(params, [rect()] * 3, [1, 2]), 3)
    expected = [0.5 * math.sin(0.05 * k + 1.0) + math.pi / 4 for k in (1, 2, 3)]
    assert targets[:, 0] == pytest.approx(expected)
    assert targets[:, 1] == pytest.approx([math.sin(1.0) + math.pi] * 3)


def test_targets_are_upstreams_step_by_step_loop_to_the_last_bit():
    """m_controller.py:16-22 as a Python loop, the reference: joint_targets' running sum must equal it bitwise."""

    def upstream(table: np.ndarray, length: int) -> np.ndarray:
        columns = []
        for amplitude, offset, frequency, phase in table.tolist():
            state, column = 0.0, []
            for _ in range(length):
                state += frequency
                column.append(amplitude * math.sin(state + phase) + offset)
            columns.append(column)
        return np.array(columns).reshape(len(table), length).T

    rng = np.random.default_rng(11)
    for _ in range(50):
        n_joints, length = int(rng.integers(0, 40)), int(rng.integers(1, 3000))
        table = rng.uniform(-1.0, 1.0, (n_joints, 4)) * rng.choice([1e-3, 1.0, math.pi, 1e3], (n_joints, 4))
        table[rng.random((n_joints, 4)) < 0.1] = -0.0
        assert joint_targets(table, length).tobytes() == upstream(table, length).tobytes()


def test_cmaes_rows_go_to_the_first_eight_modules_and_the_rest_run_their_genes():
    """REM2D_main.py:485-489 zips the 8 rows onto the first 8 tree nodes (row 0 on the root);
    Modular2DEnv.py:648-660 drives joint i with node i + 1's controller."""
    design = bush(2)
    modules = [visit.module for visit in iter_modules(design)]
    modules[9] = {**modules[9], "amplitude": 0.7, "offset": -0.2, "frequency": 0.03, "phase": 0.4}
    params = np.arange(N_PARAMS) / N_PARAMS
    table = waves(params, modules, list(range(1, 13)))
    scaled = (params.reshape(8, 4) * [1.0, math.pi, 0.1, 1.0])[1:]
    assert table[:7] == pytest.approx(scaled)
    assert table[8].tolist() == [0.7, -0.2, 0.03, 0.4]
    assert table[7].tolist() == [WAVE["amplitude"], WAVE["offset"], WAVE["frequency"], WAVE["phase"]]


def test_a_module_that_is_not_built_keeps_its_row():
    """Modular2DEnv.py:651 skips nodes without a component, but the zip (REM2D_main.py:485) counts them."""
    hanging = rect(width=1.0, height=1.0)
    design = rect(angle=math.pi, left=hanging, top=rect())  # angle pi: 'left' points straight down
    placements = layout(design)
    assert [p.expressed for p in placements] == [True, False, True]
    world = PROBLEM.build_world(design)
    assert world.joint_modules == [2] and len(world.bodies) == 2


def test_fast_loop_matches_public_pymunk_api():
    """The episode's direct Chipmunk calls give exactly what pymunk's properties give."""
    steps = CHECK_INTERVAL - 1
    design = rect(left=circle(), top=rect(right=circle()))
    modules = [visit.module for visit in iter_modules(design)]
    params = gait(3)
    fast = PYMUNK.build_world(design)
    targets = joint_targets(waves(params, modules, fast.joint_modules), steps)
    run_episode(fast, targets, PROBLEM.params.motor_gain)
    slow = PYMUNK.build_world(design)
    for row in targets:
        for j, (motor, parent, rest) in enumerate(zip(slow.motors, slow.parents, slow.rests)):
            angle = slow.bodies[j + 1].angle - slow.bodies[parent].angle - rest
            motor.rate = PROBLEM.params.motor_gain * (angle - row[j])
        slow.space.step(DT)
    assert [tuple(b.position) for b in fast.bodies] == [tuple(b.position) for b in slow.bodies]


def reference_drive(world: World, targets: np.ndarray, gain: float) -> list[float]:
    """World.drive as a Python loop over Chipmunk's functions, as it was before drive.c: the reference."""
    step, space = chipmunk.cpSpaceStep, world.space._space
    get_angle, set_rate, get_position = (
        chipmunk.cpBodyGetAngle,
        chipmunk.cpSimpleMotorSetRate,
        chipmunk.cpBodyGetPosition,
    )
    bodies = [body._body for body in world.bodies]
    joints = [
        (motor._constraint, parent, j + 1, rest)
        for j, (motor, parent, rest) in enumerate(zip(world.motors, world.parents, world.rests))
    ]
    xs = []
    for row in targets.tolist():
        angles = list(map(get_angle, bodies))
        for (motor, parent, child, rest), target in zip(joints, row):
            set_rate(motor, gain * (angles[child] - angles[parent] - rest - target))
        step(space, DT)
        xs.append(get_position(bodies[0]).x)
        if xs[-1] < 0.0 or xs[-1] > EXIT_X:  # a NaN goes on, to the instability check
            break
    return xs


class ReferenceWorld:
    """A pymunk world whose episode steps in :func:`reference_drive`."""

    def __init__(self, world: World) -> None:
        self.world = world

    def drive(self, targets: np.ndarray, gain: float) -> list[float]:
        return reference_drive(self.world, targets, gain)

    def body_states(self) -> np.ndarray:
        return self.world.body_states()

    def extend_ground(self, states: np.ndarray, steps: int) -> None:
        self.world.extend_ground(states, steps)


def random_case(seed: int) -> tuple[dict, np.ndarray]:
    """A random design of 2-8 modules and a random gait."""
    rng = np.random.default_rng(seed)
    return random_design(rng, int(rng.integers(2, 9))), rng.uniform(0.0, 1.0, N_PARAMS)


def push(x: float, y: float, vx: float):
    """Move every body by (x, y) and give it x velocity ``vx``: the early ends without waiting for them."""

    def setup(world: World) -> None:
        for body in world.bodies:
            body.position = (body.position.x + x, body.position.y + y)
            body.velocity = (vx, 0.0)

    return setup


STRONG = Rem2DProblem(engine="pymunk", motor_gain=20.0, max_motor_torque=1e3)  # flings some robots behind x = 0
ABSURD = Rem2DProblem(engine="pymunk", motor_gain=1e30, max_motor_torque=1e30)  # blows up in 2 steps


@pytest.mark.parametrize(
    "problem, design, params, length, setup, end",
    [
        pytest.param(PYMUNK, *random_case(0), 424, None, "full", id="random-0"),
        pytest.param(PYMUNK, *random_case(1), 424, None, "full", id="random-1"),
        pytest.param(PYMUNK, random_design(np.random.default_rng(2), 8), gait(2), 424, None, "full", id="8-modules"),
        pytest.param(PYMUNK, bush(2), gait(4), 300, None, "full", id="bush-13"),
        pytest.param(PYMUNK, chain(6), gait(5), 137, None, "full", id="chain-6"),
        pytest.param(PYMUNK, rect(), gait(6), 60, None, "full", id="no-joints"),
        pytest.param(PYMUNK, TOWER, TOWER_GAIT, 60, push(0.0, 0.0, -100.0), "behind", id="pushed-behind"),
        pytest.param(PYMUNK, TOWER, TOWER_GAIT, 60, push(90.0, 50.0, 100.0), "exit", id="pushed-exit"),
        pytest.param(STRONG, *random_case(3), 1500, None, "behind", id="strong-behind"),
        pytest.param(ABSURD, *random_case(0), 424, None, "failed", id="absurd-behind"),
        pytest.param(ABSURD, *random_case(8), 424, None, "failed", id="absurd-exit"),
    ],
)
def test_compiled_drive_is_the_python_loop_to_the_last_bit(problem, design, params, length, setup, end):
    """drive.c against the Python loop it replaced: same rollout, same final state, bit for bit."""
    modules = [visit.module for visit in iter_modules(design)]
    compiled, reference = problem.build_world(design), problem.build_world(design)
    if setup is not None:
        setup(compiled)
        setup(reference)
    targets = joint_targets(waves(params, modules, compiled.joint_modules), length)
    fast = run_episode(compiled, targets, problem.params.motor_gain)
    slow = run_episode(ReferenceWorld(reference), targets, problem.params.motor_gain)

    def state(world: World) -> bytes:
        return np.concatenate([world.body_states().ravel(), [body.angle for body in world.bodies]]).tobytes()

    assert (np.float64(fast.fitness).tobytes(), fast.steps, fast.unstable) == (
        np.float64(slow.fitness).tobytes(),
        slow.steps,
        slow.unstable,
    )
    assert state(compiled) == state(reference)
    ended = {
        "failed": fast.unstable is not None,
        "full": fast.steps == length and fast.unstable is None,
        "behind": fast.steps < length and fast.fitness < EXIT_X and fast.unstable is None,
        "exit": fast.steps < length and fast.fitness > EXIT_X and fast.unstable is None,
    }
    assert ended[end], fast  # each case takes the path it is named for


def test_compiled_drive_checks_the_targets_shape():
    world = PYMUNK.build_world(TOWER)
    with pytest.raises(ValueError, match=r"targets must have shape \(steps, 2\)"):
        world.drive(np.zeros((5, 3)), PROBLEM.params.motor_gain)


def test_a_missing_or_stale_compiled_loop_stops_the_import(monkeypatch, tmp_path):
    monkeypatch.setattr(native, "MODULE", "coopt.envs.rem2d._not_built")
    with pytest.raises(ImportError, match="is not built: run python setup.py build_ext --inplace"):
        native.load()
    monkeypatch.undo()
    for name in native.SOURCES:
        (tmp_path / name).write_bytes((native.HERE / name).read_bytes())
    (tmp_path / "drive.c").write_text((tmp_path / "drive.c").read_text().replace("x_high", "x_high + 1.0"))
    monkeypatch.setattr(native, "HERE", tmp_path)
    with pytest.raises(ImportError, match="compiled from other sources.*build_ext --inplace"):
        native.load()


def test_ground_is_present_wherever_the_robot_goes():
    world = PYMUNK.build_world(TOWER)
    modules = [visit.module for visit in iter_modules(TOWER)]
    run_episode(world, joint_targets(waves(TOWER_GAIT, modules, world.joint_modules), 424), PROBLEM.params.motor_gain)
    covered = [s for s in world.space.shapes if s.body is world.space.static_body]
    low, high = min(s.a.x for s in covered), max(s.b.x for s in covered)
    xs = [body.position.x for body in world.bodies]
    assert low <= min(xs) - GROUND_MARGIN and max(xs) + GROUND_MARGIN <= high


def test_ground_window_gives_the_full_terrain_result(monkeypatch):
    result = PYMUNK.episode(TOWER, TOWER_GAIT, 424, 0)
    monkeypatch.setattr("coopt.envs.rem2d.world.GROUND_MARGIN", 1000.0)  # the whole terrain at spawn
    assert PYMUNK.episode(TOWER, TOWER_GAIT, 424, 0) == result


def test_body_states_follow_module_order():
    world = PYMUNK.build_world(rect(left=circle(), top=rect(right=circle())))
    states = world.body_states()
    assert states[:, :2].tolist() == [list(body.position) for body in world.bodies]


def test_params_are_checked():
    with pytest.raises(ValueError, match="shape"):
        PROBLEM.episode(TOWER, np.zeros(8), 10, 0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        PROBLEM.episode(TOWER, np.full(N_PARAMS, 1.5), 10, 0)


# -- instability ------------------------------------------------------------


def test_absurd_motor_blows_up_and_is_flagged():
    problem = Rem2DProblem(engine="pymunk", motor_gain=1e30, max_motor_torque=1e30)  # Box2D clamps the motion
    result = problem.episode(TOWER, np.full(N_PARAMS, 0.7), 424, 0)
    assert result.failed and result.fitness == Rem2DProblem.failure_fitness
    assert result.steps < 424 and result.steps == result.physics_steps
    assert "runaway" in result.reason or "NaN" in result.reason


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
def test_sampled_designs_are_valid_rectangle_rooted_trees(seed):
    rng = np.random.default_rng(seed)
    design = PROBLEM.sample_design(rng)
    PROBLEM.validate(design)
    assert design["shape"] == "rectangle"
    assert json.loads(json.dumps(design)) == design


def test_sampled_designs_grow_like_upstreams_random_individual():
    """DirectEncoding.__init__ (direct_encoding.py:59-60): 5 mutations at 0.5 from one root.
    Each mutation can add at most one module per free site of every module it visits."""
    rng = np.random.default_rng(0)
    sizes = [count_modules(PROBLEM.sample_design(rng)) for _ in range(300)]
    assert min(sizes) >= 1 and max(sizes) <= MAX_MODULES
    assert 3 < np.mean(sizes) < 12


def test_fresh_modules_are_upstreams_prototypes_until_mutated():
    """Standard2D/Circular2D __init__: 0.2 x 0.8 and radius 0.25, angle pi/2; limitWH clamps on mutation."""
    rng = np.random.default_rng(4)
    grown = mutate_design(rect(), rng, MutationRates(0.0, 1.0, 0.1))  # morph rate 1: every free site grows
    kids = list(grown["children"].values())
    # 'left' grows surely (rate 1 / 1 module); that skips 'right' (direct_encoding.py:100-110).
    assert "left" in grown["children"] and "right" not in grown["children"]
    for kid in kids:
        body = {k: kid[k] for k in ("width", "height", "radius", "angle") if k in kid}
        assert body in ({"width": 0.2, "height": 0.8, "angle": math.pi / 2}, {"radius": 0.25, "angle": math.pi / 2})
    again = mutate_design(grown, rng, MutationRates(0.0, 0.0, 0.1))
    for kid in again["children"].values():
        assert kid.get("width", 0.5) == 0.5  # clamped up to MIN_WIDTH although nothing was drawn


def test_the_roots_children_are_never_removed():
    """direct_encoding.py:86-88: removal is skipped at depth 0."""
    rng = np.random.default_rng(1)
    design = rect(left=rect(top=rect()), top=circle())
    for _ in range(20):
        child = mutate_design(design, rng, MutationRates(0.0, 1.0, 0.1))
        assert {"left", "top"} <= child["children"].keys()


def test_offset_is_clamped_to_half_the_angle():
    """m_controller.py:212-215: minMax clamps the offset to +-angle/2 on every mutation."""
    design = {**rect(angle=1.0), "offset": 3.0}
    child = mutate_design(design, np.random.default_rng(0), MutationRates(0.0, 0.0, 0.1))
    assert child["offset"] == 0.5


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
    assert unchanged > 25


@pytest.mark.parametrize(
    ("design", "message"),
    [
        ({"shape": "triangle", "children": {}}, "unknown shape 'triangle'"),
        (rect(width=1.2), "gene out of range: root width = 1.2"),
        (rect(width=0.3), "gene out of range: root width = 0.3"),
        (rect(top=circle(radius=0.1)), "gene out of range: root.top radius"),
        (rect(height=math.nan), "gene out of range: root height"),
        ({**rect(), "frequency": 0.2}, "gene out of range: root frequency"),
        (rect(left=bush(3)), "too many modules"),
        (chain(MAX_DEPTH + 2), "too deep"),
        ({**rect(), "children": {"bottom": circle()}}, "bad site name 'bottom' at root"),
        ([1, 2], "malformed design: root is a list"),
        ({"shape": "circle", "children": {}}, "lacks ['amplitude', 'angle', 'frequency', 'offset', 'phase', 'radius']"),
        ({**rect(), "colour": "red"}, "unknown keys ['colour']"),
        (rect(width="wide"), "root width is 'wide', not a number"),
        ({**rect(), "children": [circle()]}, "children is a list"),
        (rect(left=rect(right="x")), "malformed design: root.left.right is a str"),
        (rect(top={**circle(), "children": {"top": circle()}}), "circle with children at root.top"),
        (circle(), "root is a circle"),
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
    PROBLEM.validate(rect(width=0.2, height=0.8))  # a fresh prototype


def test_complexity_is_the_module_count():
    """REM2D_main.py:360: morphology_size = genome.n_modules; controller_size = len(moduleList) = 8."""
    design = rect(left=circle(), right=rect(top=circle()), top=circle())
    complexity = PROBLEM.complexity(design)
    assert complexity.value == 5
    assert complexity.detail == {"modules": 5, "built_modules": 5, "joints": 4, "controller_size": 8}
    hanging = rect(angle=math.pi, left=rect(width=1.0, height=1.0))
    assert PROBLEM.complexity(hanging).detail["built_modules"] == 1


def test_visit_order_is_depth_first_left_right_top():
    design = rect(top=circle(0.5), left=rect(right=circle(0.25)), right=circle(0.4))
    sites = [(visit.parent, visit.site) for visit in iter_modules(design)]
    assert sites == [(-1, None), (0, "left"), (1, "right"), (0, "right"), (0, "top")]


# -- geometry and terrain ---------------------------------------------------


def test_children_hang_from_their_parent_site():
    design = rect(angle=1.1, left=rect(right=circle()), right=rect(top=circle()), top=rect(left=circle()))
    world = PYMUNK.build_world(design)
    for placement, child in zip(layout(design)[1:], world.bodies[1:]):
        parent = world.bodies[placement.parent]
        a = parent.local_to_world(placement.anchor_parent)
        b = child.local_to_world(placement.anchor_child)
        assert a.get_distance(b) < 1e-9
        assert child.angle - parent.angle == pytest.approx(placement.rest_angle, abs=1e-12)


def test_sites_follow_the_parents_angle_gene():
    """simple_module.py get_global_position_of_connection_site: ray at con.x * angle + pi/2, left = -1."""
    parent = rect(width=0.8, height=0.6, angle=math.pi / 2)
    left, right, top = layout(rect(**{**parent, "children": {}}, left=circle(), right=circle(), top=circle()))[1:]
    assert left.anchor_parent == pytest.approx((0.4, 0.0)) and left.rest_angle == -math.pi / 2
    assert right.anchor_parent == pytest.approx((-0.4, 0.0)) and right.rest_angle == math.pi / 2
    assert top.anchor_parent == pytest.approx((0.0, 0.3)) and top.rest_angle == 0.0
    tilted = layout(rect(angle=math.pi / 4, left=circle()))[1]
    assert tilted.anchor_parent == pytest.approx((0.3, 0.3))  # the ray at 45 degrees meets the top edge


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_built_modules_clear_the_ground_by_their_reach(seed):
    """Standard2D.create / Circular2D.create drop a module whose centre is within reach of TERRAIN_HEIGHT."""
    placements = layout(PROBLEM.sample_design(np.random.default_rng(seed)))
    assert placements[0].position == SPAWN == (5.0, TERRAIN_HEIGHT + 2)
    for placement in placements:
        if placement.expressed:
            assert placement.position[1] - placement.reach() >= TERRAIN_HEIGHT
            assert placements[placement.parent].expressed or placement.parent < 0


def test_terrain_is_upstreams_for_seed_4():
    """gym 0.21 seeding.np_random(4) + Modular2DEnv._generate_terrain, run by
    benchmarks/rem2d_reference/study_env.py: these heights are the study's own."""
    terrain = make_terrain(4)
    assert PROBLEM.terrain == terrain and PROBLEM.params.terrain_seed == 4
    assert terrain.heights[22] == pytest.approx(STUDY_TERRAIN_4[0], abs=1e-12)
    assert terrain.heights[199] == pytest.approx(STUDY_TERRAIN_4[1], abs=1e-12)


def test_terrain_is_fixed_flat_at_the_start_and_rough_later():
    terrain = make_terrain(0)
    assert terrain == make_terrain(0) != make_terrain(1)
    assert len(terrain.heights) == TERRAIN_POINTS
    assert set(terrain.heights[: TERRAIN_STARTPAD + 1]) == {TERRAIN_HEIGHT}
    steps = np.abs(np.diff(terrain.heights))
    assert steps[150:].mean() > 2 * steps[25:75].mean()


# -- problem parameters -----------------------------------------------------


def test_problem_parameters_are_checked():
    for params, message in (
        ({"iterations_per_step": 10}, "iterations_per_step: unknown field"),
        ({"solver_iterations": 0}, "solver_iterations: Input should be greater than or equal to 1"),
        ({"morph_mutation_prob": 1.5}, "morph_mutation_prob: Input should be less than or equal to 1"),
        (
            {"param_mutation_prob": 0.0, "morph_mutation_prob": 0.0},
            "force_change: needs param_mutation_prob or morph_mutation_prob above 0,"
            " otherwise no child ever differs from its parent",
        ),
        ({"terrain_seed": 1.5}, "terrain_seed: Input should be a valid integer"),
    ):
        with pytest.raises(ValidationError) as refused:
            Rem2DProblem(**params)
        assert describe(refused.value) == message


@settings(max_examples=20, deadline=None)
@given(seeds, st.integers(min_value=1, max_value=MAX_MODULES))
def test_random_design_has_exactly_the_asked_module_count(seed, n_modules):
    design = random_design(np.random.default_rng(seed), n_modules)
    PROBLEM.validate(design)
    assert count_modules(design) == n_modules
