"""rem2d's Box2D engine: the study's constants, its world as built, fitnesses pinned from the study's env,
engine choice. The live comparison with the study's env is benchmarks/rem2d_reference.py (it needs that env)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopt.envs.rem2d import Rem2DProblem
from coopt.envs.rem2d.box2d_world import (
    GROUND_CATEGORY,
    MODULE_CATEGORY,
    MODULE_MASK,
    POSITION_ITERATIONS,
    VELOCITY_ITERATIONS,
)
from coopt.envs.rem2d.controller import N_PARAMS, PARAM_SCALES
from coopt.envs.rem2d.episode import run_episode
from coopt.envs.rem2d.geometry import layout
from coopt.envs.rem2d.problem import ENGINES, MOTOR_GAIN, Rem2DParams
from coopt.envs.rem2d.world import DT, JOINT_LIMIT, MAX_MOTOR_TORQUE, MODULE_DENSITY, MODULE_FRICTION, TERRAIN_FRICTION
from coopt.services.experiment.spec import SpecError, validate

BOX2D = Rem2DProblem(engine="box2d")
WAVE = {"amplitude": 0.5, "phase": 0.0, "frequency": 0.05, "offset": 0.0}


def rect(width: float = 0.8, height: float = 0.6, angle: float = math.pi / 2, **children: dict) -> dict:
    return {"shape": "rectangle", "width": width, "height": height, "angle": angle, **WAVE, "children": children}


def circle(radius: float = 0.3, angle: float = math.pi / 2) -> dict:
    return {"shape": "circle", "radius": radius, "angle": angle, **WAVE, "children": {}}


TOWER = rect(top=rect(top=circle()))
# Side joints spawned beyond +-pi/2 from the parent (angle gene 2.5), a tilted grandchild.
BENT = rect(angle=2.5, left=rect(), right=circle(), top=rect(angle=1.0, left=circle()))
# Fitness of 424-step episodes in the study's own env (gym_rem2D on pybox2d 2.3.10, terrain seed 4),
# printed by benchmarks/rem2d_reference/study_env.py for these designs and controllers.
STUDY_FITNESS = [
    (TOWER, 9, 5.949028968811035),
    (BENT, 5, 6.221206188201904),
]


def gait(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 1, N_PARAMS)


def test_the_studys_constants():
    # Modular2DEnv.py:27 (FPS 50) and :662 world.Step(1.0/FPS, 6*30, 2*30)
    assert DT == 1 / 50 and (VELOCITY_ITERATIONS, POSITION_ITERATIONS) == (180, 60)
    # Modular2DEnv.py:63 FRICTION = 2.5, :174 categoryBits=0x0001 on the terrain edges
    assert TERRAIN_FRICTION == 2.5 and GROUND_CATEGORY == 0x0001
    # simple_module.py:286-292 and circular_module.py:191-197: density 1, friction 0.1, 0x0020 / 0x001
    assert (MODULE_DENSITY, MODULE_FRICTION, MODULE_CATEGORY, MODULE_MASK) == (1.0, 0.1, 0x0020, 0x0001)
    # simple_module.py:52 / circular_module.py:52 torque = 50; module_utility.py:28-29 limits -+pi/2
    assert MAX_MOTOR_TORQUE == 50.0 and JOINT_LIMIT == math.pi / 2
    # Modular2DEnv.py:615 proportional = 1.9
    assert MOTOR_GAIN == 1.9
    # REM2D_main.py:85-88: MAX_AMP 1.0, MAX_OFFSET 3.14159265358979, MAX_FREQUENCY 0.1, MAX_PHASE 1.0
    assert PARAM_SCALES.tolist() == [1.0, 3.14159265358979, 0.1, 1.0]


def test_the_world_is_built_as_the_studys():
    world = BOX2D.build_world(BENT)
    bodies = list(world.world.bodies)
    ground = [body for body in bodies if body.type == 0]  # b2_staticBody
    assert len(ground) == len(BOX2D.terrain.points) - 1 == 199
    for body in ground:
        (fixture,) = body.fixtures
        assert fixture.friction == pytest.approx(2.5) and fixture.filterData.categoryBits == 0x0001
    for body in world.bodies:
        (fixture,) = body.fixtures
        assert fixture.density == 1.0 and fixture.friction == pytest.approx(0.1) and fixture.restitution == 0.0
        assert (fixture.filterData.categoryBits, fixture.filterData.maskBits) == (0x0020, 0x0001)
    placements = [p for p in layout(BENT) if p.expressed]
    assert [body.position[1] for body in world.bodies] == pytest.approx([p.position[1] for p in placements], abs=1e-6)
    for joint, placement in zip(world.joints, placements[1:]):
        assert joint.limitEnabled and joint.motorEnabled and joint.motorSpeed == 0.0
        assert joint.limits == pytest.approx((-math.pi / 2, math.pi / 2))
        assert joint.GetMaxMotorTorque() == 50.0
        # module_utility.py:19-31 passes no referenceAngle, so pybox2d sets bodyB.angle - bodyA.angle:
        # every joint starts at angle 0, its limits and targets count from the spawn pose.
        assert joint.GetReferenceAngle() == pytest.approx(placement.rest_angle, abs=1e-6)
        assert joint.angle == pytest.approx(0.0, abs=1e-6)
    assert placements[1].rest_angle == pytest.approx(-2.5)  # beyond the limit, yet the joint is at 0


@pytest.mark.parametrize(("design", "seed", "fitness"), STUDY_FITNESS)
def test_box2d_gives_the_studys_fitness_to_the_bit(design, seed, fitness):
    result = BOX2D.episode(design, gait(seed), 424, 0)
    assert result.fitness == fitness and not result.failed


def test_both_engines_run_the_same_design_to_a_finite_fitness():
    fitnesses = {}
    for engine in ENGINES:
        problem = Rem2DProblem(engine=engine)
        result = problem.episode(BENT, gait(5), 200, 0)
        assert math.isfinite(result.fitness) and not result.failed
        assert (result.steps, result.physics_steps) == (201, 200)
        assert problem.build_world(BENT).joint_modules == [1, 2, 3, 4]
        fitnesses[engine] = result.fitness
    assert fitnesses["box2d"] != fitnesses["pymunk"]
    assert Rem2DParams().engine == "box2d" and Rem2DProblem().params.engine == "box2d"


def test_box2d_early_ends():
    """REM2D_main.py:519-526: x < 0 breaks with the last positive x; x > 100 adds (length - i) / length."""
    world = BOX2D.build_world(TOWER)
    for body in world.bodies:
        body.linearVelocity = (-100.0, 0.0)  # Box2D moves at most 2 m per step: x 5 -> 3 -> 1 -> -1
    rollout = run_episode(world, np.zeros((50, 2)), MOTOR_GAIN)
    assert rollout.steps == 3 and 0.0 < rollout.fitness < 2.0 and rollout.unstable is None
    world = BOX2D.build_world(TOWER)
    for body in world.bodies:
        body.position = (body.position[0] + 94.0, body.position[1] + 50.0)
        body.linearVelocity = (100.0, 0.0)
    rollout = run_episode(world, np.zeros((10, 2)), MOTOR_GAIN)
    assert rollout.steps == 1
    assert rollout.fitness == pytest.approx(world.bodies[0].position[0] + 1.0)


def test_box2d_nan_is_flagged():
    world = BOX2D.build_world(TOWER)
    world.bodies[1].linearVelocity = (math.nan, 0.0)
    rollout = run_episode(world, np.zeros((30, 2)), MOTOR_GAIN)
    assert rollout.unstable is not None and math.isnan(rollout.fitness)


def test_a_bad_engine_is_refused_naming_the_field():
    for bad in ("chipmunk", 3, None):
        with pytest.raises(ValueError, match=r"engine\n  Input should be 'box2d' or 'pymunk'"):
            Rem2DProblem(engine=bad)
    spec = {
        "name": "t",
        "problem": "rem2d",
        "total_steps": 100_000,
        "seeds": 1,
        "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
        "problem_params": {"engine": "ode"},
    }
    with pytest.raises(SpecError, match=r"^problem_params\.engine: unknown engine 'ode'; known: 'box2d' or 'pymunk'$"):
        validate(spec)
    assert validate({**spec, "problem_params": {"engine": "pymunk"}}).problem_params == {"engine": "pymunk"}
