"""The Gymnasium view of every problem: check_env passes (rendering too), and an episode driven by a
controller's own targets scores what the problem's episode (or replay) scores for that controller, bit for bit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import coopt
from coopt.envs.base import InvalidDesign
from coopt.envs.registry import make_problem
from coopt.envs.rem2d import design as rem2d_design
from coopt.envs.rem2d.controller import joint_targets as rem2d_targets
from coopt.envs.rem2d.controller import waves
from coopt.envs.rem3d.assembly import SERVO_LIMIT
from coopt.envs.rem3d.controller import PARAMS_PER_JOINT
from coopt.envs.rem3d.controller import joint_targets as rem3d_targets
from coopt.envs.rem3d.world import DT as REM3D_DT
from coopt.services.experiment.spec import SpecError


def designs(problem, count, seed=0, keep=lambda d: True):
    rng = np.random.default_rng(seed)
    found = []
    while len(found) < count:
        design = problem.sample_design(rng)
        if keep(design):
            found.append(design)
    return found


def play(env, actions):
    """Step ``env`` through ``actions`` until it ends; the return, the last info and the steps taken."""
    env.reset(seed=0)
    total = 0.0
    for k, action in enumerate(actions, 1):
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            return total, info, k, truncated
    raise AssertionError("the episode did not end after its length")


@pytest.mark.parametrize(
    "problem, params",
    [
        ("rem2d", {"length": 40}),
        ("rem2d", {"length": 40, "engine": "pymunk"}),
        ("rem3d", {"length": 30}),
        ("robogrammar", {"length": 8}),
        ("evogym", {}),
    ],
)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_for_every_problem(problem, params, render_mode):
    instance = make_problem(problem, {k: v for k, v in params.items() if k != "length"})
    design = designs(instance, 1, keep=lambda d: problem != "rem3d" or instance.n_params(d) > 0)[0]
    env = coopt.make_env(problem, design, render_mode=render_mode, **params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice (normalised action boxes, unbounded observations), not failures
        check_env(env)  # with a render mode it checks render()'s frame (evogym's: every declared mode, made anew)
    if "length" in params:
        _, info, steps, truncated = play(env, [env.action_space.sample()] * params["length"])
        assert (steps, truncated) == (params["length"], True) or info["failed"]


@pytest.mark.parametrize("engine", ["box2d", "pymunk"])
def test_rem2d_env_scores_the_episode_of_the_same_targets(engine):
    problem = make_problem("rem2d", {"engine": engine})
    rng = np.random.default_rng(1)
    for design in designs(problem, 3, seed=2):
        params, length = rng.random(32), 120
        expected = problem.episode(design, params, length, seed=0)
        modules = [visit.module for visit in rem2d_design.iter_modules(design)]
        targets = rem2d_targets(waves(params, modules, problem.build_world(design).joint_modules), length)
        total, info, steps, _ = play(coopt.make_env("rem2d", design, engine=engine, length=length), targets)
        assert info["fitness"] == expected.fitness and steps == expected.physics_steps
        assert total == pytest.approx(expected.fitness, rel=1e-9)


def test_rem3d_env_scores_the_episode_of_the_same_targets():
    problem = make_problem("rem3d", {})
    rng = np.random.default_rng(1)
    for design in designs(problem, 2, seed=3, keep=lambda d: problem.n_params(d) > 0):
        assembly = problem.assemble(design)
        params, length = rng.random(problem.n_params(design)), 100
        expected = problem.episode(design, params, length, seed=0)
        rows = params.reshape(assembly.controller_rows, PARAMS_PER_JOINT)[list(assembly.rows)]
        targets = rem3d_targets(rows.ravel(), len(assembly.rows), length, REM3D_DT, SERVO_LIMIT)
        total, info, steps, _ = play(coopt.make_env("rem3d", design, length=length), targets)
        assert info["fitness"] == expected.fitness and steps == expected.steps
        assert total == pytest.approx(expected.fitness, rel=1e-9, abs=1e-12)


def test_robogrammar_env_scores_the_replay_of_the_same_inputs():
    problem = make_problem("robogrammar", {})
    rng = np.random.default_rng(1)
    for design in designs(problem, 2, seed=4):
        env = coopt.make_env("robogrammar", design, length=12)
        inputs = rng.uniform(-0.5, 0.5, (12, env.action_space.shape[0]))
        expected = problem.replay(design, inputs)
        total, info, steps, _ = play(env, inputs)
        assert info["fitness"] == expected.fitness and steps == expected.steps
        assert total == pytest.approx(expected.fitness, rel=1e-9)


def test_bad_input_is_named():
    with pytest.raises(InvalidDesign):
        coopt.make_env("rem2d", {"root": "cube"})
    with pytest.raises(SpecError, match="problem_params.length: must be a positive integer"):
        coopt.make_env("rem2d", designs(make_problem("rem2d", {}), 1)[0], length=0)
    with pytest.raises(SpecError, match="problem: unknown problem 'rem4d'"):
        coopt.make_env("rem4d", {})
    rem3d = make_problem("rem3d", {})
    servoless = designs(rem3d, 1, keep=lambda d: rem3d.n_params(d) == 0)[0]
    with pytest.raises(ValueError, match="design: the genome has no servos"):
        coopt.make_env("rem3d", servoless)
