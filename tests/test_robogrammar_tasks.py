"""RoboGrammar's tasks (examples/design_search/tasks.py) on MuJoCo: geometry, heightfield, objective, horizon."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from coopt.envs.registry import PROBLEMS
from coopt.envs.robogrammar import designs
from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.envs.robogrammar.simulation import build_model
from coopt.envs.robogrammar.tasks import BUILDERS, DEFAULT_TASK, task
from coopt.workers.learners.mppi import MPPI

UPSTREAM = {
    "FlatTerrainTask",
    "RidgedTerrainTask",
    "GapTerrainTask",
    "SteppedTerrainTask",
    "WallTerrainTask",
    "FrozenLakeTask",
    "HillTerrainTask",
    "NewRidgedTerrainTask",
    "NewRidgedTerrainTask2",
    "NewGapTerrainTask",
    "NewSteppedTerrainTask1",
    "NewSteppedTerrainTask2",
    "NewSteppedTerrainTask3",
    "NewSteppedTerrainTask4",
    "NewWallTerrainTask",
}


def test_every_task_class_of_upstreams_tasks_py_is_offered_and_the_study_s_is_the_default():
    assert set(BUILDERS) == UPSTREAM
    assert DEFAULT_TASK == "FlatTerrainTask" and RoboGrammarProblem().params.task == "FlatTerrainTask"
    with pytest.raises(ValueError, match=r"^problem_params\.task: unknown task 'MoonTask'; known: 'FlatTerrainTask', "):
        PROBLEMS.build("robogrammar", task="MoonTask")


def test_geometry_checked_by_hand():
    first = np.random.RandomState(0).normal()  # 1.764052345967664, the first draw of every seeded task
    ridged = task("RidgedTerrainTask")
    assert ridged.boxes[0].half_extents == (20.0, 1.0, 10.0) and ridged.boxes[0].centre == (0.0, -1.0, 0.0)
    bump = ridged.boxes[1]
    assert bump.centre == (0.5 + 0.1 * first, -0.2 + 0.02, 0.0) and bump.half_extents == (0.1, 0.2, 10.0)
    assert bump.centre[1] + bump.half_extents[1] == pytest.approx(0.02)  # 2 cm above the ground
    assert ridged.boxes[20].centre[1] + 0.2 == pytest.approx(0.4)  # the 20th: 40 cm

    gap = task("GapTerrainTask")
    platforms, floor = gap.boxes[:-1], gap.boxes[-1]
    assert len(platforms) == 21 and floor.centre == (0.0, -2.0, 0.0) and floor.half_extents == (20.0, 1.0, 10.0)
    gap0 = 0.5 + 0.1 * first  # the first gap's centre; it is 0.1 wide
    assert platforms[0].centre[0] - platforms[0].half_extents[0] == pytest.approx(-20.0)
    assert platforms[0].centre[0] + platforms[0].half_extents[0] == pytest.approx(gap0 - 0.05)
    assert platforms[1].centre[0] - platforms[1].half_extents[0] == pytest.approx(gap0 + 0.05)
    assert platforms[-1].centre[0] + platforms[-1].half_extents[0] == pytest.approx(20.0)
    assert platforms[0].centre[1] == -1.0  # normal(0, 0.01 x 0): the first platform's top is y = 0

    stairs = task("NewSteppedTerrainTask1")
    tops = [b.centre[1] + b.half_extents[1] for b in stairs.boxes]
    assert tops == pytest.approx([0.07 * i for i in range(len(tops))]) and len(tops) == 68
    assert stairs.boxes[1].centre[0] - stairs.boxes[1].half_extents[0] == pytest.approx(0.5)  # first riser at x 0.5

    walls = task("WallTerrainTask")
    assert walls.horizon == 32 and len(walls.boxes) == 13 and task("NewWallTerrainTask").horizon == 32
    assert [b.centre[2] for b in task("NewWallTerrainTask").boxes[3:]] == [-0.5, 0.5] * 5

    assert all(t.horizon == 16 for name, t in map(lambda n: (n, task(n)), UPSTREAM) if "Wall" not in name)
    assert task("FrozenLakeTask").boxes[0].friction == 0.05
    assert task("NewGapTerrainTask").objective.velocity == 3.0 and task("NewRidgedTerrainTask").objective.up == 1.0


@pytest.fixture(scope="module")
def hill():
    problem = RoboGrammarProblem(task="HillTerrainTask")
    view = problem.rollout_model({"rules": designs.SNAKE})
    data = mujoco.MjData(view.model)
    mujoco.mj_forward(view.model, data)
    return task("HillTerrainTask").heightfield, view.model, data


def surface(model, data, x: float, z: float) -> float:
    """World y where a ray straight down at (x, z) meets the terrain (away from the robot, which is near x = 0)."""
    geom = np.zeros(1, dtype=np.int32)
    distance = mujoco.mj_ray(model, data, np.array([x, 5.0, z]), np.array([0.0, -1.0, 0.0]), None, 1, -1, geom)
    assert model.geom(geom[0]).name == "terrain"
    return 5.0 - distance


def test_the_hill_heightfield_stands_where_bullet_puts_it(hill):
    field, model, data = hill
    assert field.heights.shape == (97, 33) and field.centre == (20.0, -0.25, 0.0)
    spacing = 60.0 / 96, 20.0 / 32  # metres between grid points along x and z
    for row, column in [(20, 1), (40, 16), (95, 31), (70, 5), (33, 29)]:
        x, z = -10.0 + row * spacing[0], -10.0 + column * spacing[1]
        expected = -0.25 + (field.heights[row, column] - 0.5) * 0.5  # Bullet: centred on its [0, 1] range, x 0.5
        assert field.height_at(row, column) == pytest.approx(expected, abs=1e-15)
        assert surface(model, data, x, z) == pytest.approx(expected, abs=1e-6)  # MuJoCo stores float32 heights
    # inside a cell, Bullet's split: the diagonal from (row + 1, column) to (row, column + 1)
    for row, column in [(20, 10), (55, 3), (80, 25)]:
        h = field.heights
        x, z = -10.0 + (row + 0.5) * spacing[0], -10.0 + (column + 0.5) * spacing[1]
        diagonal = -0.25 + ((h[row + 1, column] + h[row, column + 1]) / 2 - 0.5) * 0.5
        assert surface(model, data, x, z) == pytest.approx(diagonal, abs=1e-6)


def test_friction_combines_link_and_prop_as_bullet_does():
    snake = {"rules": designs.SNAKE}
    lake = RoboGrammarProblem(task="FrozenLakeTask").rollout_model(snake).model
    flat = RoboGrammarProblem().rollout_model(snake).model
    assert lake.geom("floor").friction[0] == pytest.approx(0.9 * 0.05)
    assert flat.geom("floor").friction[0] == pytest.approx(0.9 * 0.5)


def test_each_task_s_objective_weights_the_base_s_direction_up_axis_and_speed():
    snake = {"rules": designs.SNAKE}
    study = RoboGrammarProblem().rollout_model(snake)
    new = RoboGrammarProblem(task="NewRidgedTerrainTask").rollout_model(snake)  # -1, 1, 8
    state = new.initial_state.copy()  # turned 180 degrees about y, at rest
    assert study.rewards(state) == pytest.approx(4.0) and new.rewards(state) == pytest.approx(2.0)
    state[1 + new.model.nq] = 0.5  # moving forward at 0.5 m/s
    assert study.rewards(state) == pytest.approx(5.0) and new.rewards(state) == pytest.approx(6.0)
    # on a fixed trajectory (holding every joint at 0 for a second, on the flat part before the ridges)
    states, _ = rollout.rollout(
        new.model, mujoco.MjData(new.model), new.initial_state[None], np.zeros((1, 240, new.model.nu))
    )
    assert new.rewards(states[0]) == pytest.approx(np.full(240, 2.0), abs=1e-3)


def test_the_study_s_task_builds_the_model_it_built_before():
    robot = RoboGrammarProblem().robot({"rules": designs.QUADRUPED})
    default, explicit = build_model(robot), build_model(robot, task(DEFAULT_TASK))
    assert default.ngeom == explicit.ngeom and np.array_equal(default.geom_size, explicit.geom_size)
    assert default.geom("floor").size.tolist() == [40.0, 1.0, 10.0] and default.geom("floor").pos[1] == -1.0
    # the pinned training of this design before the tasks existed (MPPI, 16 first samples, 8 x 12, seed 3)
    outcome = list(MPPI(first_samples=16).train(RoboGrammarProblem(), {"rules": designs.SNAKE}, 8, 12, seed=3))[-1]
    assert outcome.fitness == 4.120566428116935 and outcome.physics_steps == 28864


@pytest.mark.parametrize("name", sorted(UPSTREAM))
def test_a_random_design_trains_on_every_task_with_the_task_s_horizon(name):
    problem = RoboGrammarProblem(task=name)
    design = problem.sample_design(np.random.default_rng(1))
    first, quantity, length = 4, 3, 2
    outcome = list(MPPI(first_samples=first).train(problem, design, quantity, length, seed=0))[-1]
    horizon = task(name).horizon
    assert np.isfinite(outcome.fitness) and outcome.steps == quantity * length
    assert outcome.physics_steps == (first + length * quantity) * horizon * 16 + length * 16
    replayed = problem.replay(design, np.array(outcome.controller["inputs"]))
    assert replayed.fitness == outcome.fitness


def test_a_design_on_a_terrain_renders_without_the_flat_floor_s_checker():
    problem = RoboGrammarProblem(task="GapTerrainTask")
    env = problem.make_env({"rules": designs.SNAKE}, 2, render_mode="rgb_array", render_size=(64, 48))
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and not env._renderer.checker
    env.close()
