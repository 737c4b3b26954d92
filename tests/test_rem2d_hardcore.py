"""gym-rem 2D's hardcore terrain (upstream's Modular2DEnv.hardcore): stumps, pits and stairs on both engines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopt.envs.rem2d import Rem2DProblem
from coopt.envs.rem2d.terrain import TERRAIN_HEIGHT, TERRAIN_STEP, make_terrain
from coopt.services.experiment.spec import SpecError, parse_spec_text, validate

BLOCK = {
    "shape": "rectangle",
    "width": 0.6,
    "height": 0.6,
    "angle": math.pi / 2,
    "amplitude": 0.0,
    "phase": 0.0,
    "frequency": 0.0,
    "offset": 0.0,
    "children": {},
}


def test_the_study_s_terrain_is_unchanged_and_has_no_obstacles():
    plain = make_terrain(4)
    assert plain.obstacles == () and make_terrain(4, hardcore=False) == plain
    assert Rem2DProblem().params.hardcore is False and Rem2DProblem().terrain == plain
    hard = make_terrain(4, hardcore=True)
    assert hard.heights[:21] == plain.heights[:21]  # the same start pad and first grass, drawn the same way


def test_hardcore_obstacles_checked_by_hand():
    """Seed 4: stairs right after the start pad, as the generator's state machine makes them."""
    terrain = make_terrain(4, hardcore=True)
    # the start pad's counter (20) runs out at point 19; point 20 starts the drawn obstacle
    first = terrain.obstacles[0]
    assert first[0] == (20 * TERRAIN_STEP, TERRAIN_HEIGHT) and len(first) == 4
    tread = first[1][0] - first[0][0]
    assert tread == pytest.approx(4 * TERRAIN_STEP)  # stair_width is randint(4, 5): always 4
    assert first[0][1] - first[2][1] == pytest.approx(TERRAIN_STEP)  # one step thick
    # every obstacle is an axis-aligned quadrilateral on the terrain's x range
    for polygon in terrain.obstacles:
        xs, ys = {x for x, _ in polygon}, {y for _, y in polygon}
        assert len(polygon) == 4 and len(xs) == 2 and len(ys) == 2
        assert 0 <= min(xs) and max(xs) <= 200 * TERRAIN_STEP + 5
    kinds = {len(make_terrain(seed, hardcore=True).obstacles) for seed in range(10)}
    assert min(kinds) > 0


def test_a_pit_drops_the_ground_four_steps_between_two_walls():
    for seed in range(30):
        terrain = make_terrain(seed, hardcore=True)
        walls = [p for p in terrain.obstacles if p[0][1] - p[2][1] == pytest.approx(4 * TERRAIN_STEP)]
        if walls:
            break
    left = walls[0]
    i = round(left[0][0] / TERRAIN_STEP)  # the pit's first point, at the ground's height
    top = terrain.heights[i]
    assert left[0][1] == top and terrain.heights[i + 1] == pytest.approx(top - 4 * TERRAIN_STEP)


@pytest.mark.parametrize("engine", ["box2d", "pymunk"])
def test_a_block_dropped_on_an_obstacle_rests_on_it(engine):
    problem = Rem2DProblem(engine=engine, hardcore=True)
    terrain = problem.terrain
    polygon = next(p for p in terrain.obstacles if p[1][0] - p[0][0] >= 0.9)  # one wide enough to land on
    x = (polygon[0][0] + polygon[1][0]) / 2
    top = max(y for _, y in polygon)
    i = int(x // TERRAIN_STEP)
    assert top > max(terrain.heights[i], terrain.heights[i + 1]) + 0.2  # the obstacle stands above the ground
    world = problem.build_world(BLOCK)
    root = world.bodies[0]
    root.position = (x, top + 0.5)
    states = np.array([[x, top, 0.0, 0.0, 0.0]])
    world.extend_ground(states, 100)  # pymunk adds the ground (and the obstacles) near the robot
    for _ in range(150):  # 3 s of falling and settling, as each engine's episode steps
        if engine == "box2d":
            world.world.Step(1 / 50, 180, 60)
        else:
            world.space.step(1 / 50)
    assert root.position[1] == pytest.approx(top + 0.3, abs=0.05)  # half the block's height above the top


def test_a_spec_takes_hardcore_and_refuses_a_bad_value_naming_the_field():
    text = "name: h\nproblem: rem2d\ntotal_steps: 100000\nseeds: 1\nstrategies: [{name: single_phase, budget_per_design: 1}]\n"
    assert validate(parse_spec_text(text + "problem_params: {hardcore: true}\n")).problem_params["hardcore"] is True
    with pytest.raises(SpecError, match=r"problem_params\.hardcore"):
        validate(parse_spec_text(text + "problem_params: {hardcore: sometimes}\n"))


@pytest.mark.parametrize("engine", ["box2d", "pymunk"])
def test_an_episode_on_the_hardcore_terrain_runs_on_both_engines(engine):
    problem = Rem2DProblem(engine=engine, hardcore=True)
    design = problem.sample_design(np.random.default_rng(3))
    controller = np.random.default_rng(4).uniform(0, 1, problem.n_params(design))
    result = problem.episode(design, controller, 424, 0)
    assert math.isfinite(result.fitness) and result.steps == 425
