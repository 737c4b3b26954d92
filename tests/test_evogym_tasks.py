"""Every Evogym task (``problem_params.task``): the list is evogym's registry, each task's env is
evogym's own (cap, spaces, rewards), a random body builds and PPO trains a few updates on it, the
tasks that draw from Python's ``random`` replay from their seed, instabilities are the simulator's
verdict, ``body_shape`` sets the grid, bad input names the field, and a spec that names the study's
task writes the rows of one that does not."""

from __future__ import annotations

import random

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from coopt.envs.base import InvalidDesign
from coopt.envs.evogym.design import connections
from coopt.envs.evogym.env import make_task_env
from coopt.envs.evogym.problem import EvogymProblem
from coopt.envs.evogym.tasks import LEFT_OUT, STUDY_TASK, TASKS, evogym_registrations, task_spec
from coopt.services.experiment.spec import validate
from coopt.workers.learners.base import TrainingOutcome
from coopt.workers.learners.ppo import PPO
from tests.in_process import in_process_rows

EPISODE = 16  # the short episodes the PPO check plays, so 32 tasks stay cheap


class Short(EvogymProblem):
    """A task with its episodes cut at 16 steps: the training and the evaluation stay a few dozen steps."""

    episode_cap = EPISODE

    def make_env(self, design, length=None, **rendering):
        return gym.wrappers.TimeLimit(super().make_env(design, **rendering), max_episode_steps=EPISODE)


def test_the_tasks_are_evogyms_registry_in_its_order_with_its_caps():
    registered = evogym_registrations()
    assert [name for name in registered if name not in LEFT_OUT] == list(TASKS) and len(TASKS) == 31
    assert set(LEFT_OUT) == {"Traverser-v0"} <= set(registered)
    for name in TASKS:
        assert task_spec(name).episode_cap == registered[name].max_episode_steps
        assert EvogymProblem(task=name).episode_cap == registered[name].max_episode_steps
    assert EvogymProblem().params.task == STUDY_TASK == "Walker-v0" and EvogymProblem().episode_cap == 500


@pytest.mark.parametrize("task", TASKS)
def test_a_random_body_builds_and_trains_a_few_ppo_updates_on_every_task(task):
    problem = Short(task=task)
    design = problem.sample_design(np.random.default_rng(TASKS.index(task)))
    body = np.asarray(design["body"])
    env = problem.make_env(design)
    observation, _ = env.reset(seed=0)
    # evogym's own env beside it (with the connections: without, evogym reads uninitialised memory)
    # Catcher-v0 and BidirectionalWalker-v0 draw from Python's random: ours from Random(seed) as it is built
    # (seed 0) and reset, so evogym's draws the same from the global one seeded so
    random.seed(0)
    evogym_env = gym.make(task, body=body.astype(float), connections=connections(body), disable_env_checker=True)
    random.seed(0)
    upstream, _ = evogym_env.reset(seed=0)
    # the task's own spaces: one action per actuator voxel, its observation (sized by body and task)
    assert env.action_space.shape == (int(np.isin(body, (3, 4)).sum()),) == evogym_env.action_space.shape
    assert observation.shape == env.observation_space.shape == evogym_env.observation_space.shape
    np.testing.assert_array_equal(observation, upstream)
    action = np.full(env.action_space.shape, 1.3)
    ours, theirs = env.step(action), evogym_env.step(action)
    np.testing.assert_array_equal(ours[0], theirs[0])
    assert ours[1] == theirs[1]  # evogym's reward
    env.close()
    evogym_env.close()

    *progress, outcome = PPO().train(problem, design, quantity=2, length=8, seed=0)
    assert isinstance(outcome, TrainingOutcome) and not outcome.failed, outcome.failure_reason
    assert np.isfinite(outcome.fitness) and outcome.fitness == progress[-1].best_fitness
    evaluation = outcome.controller["evaluation_steps"]
    assert outcome.steps == (2 + 1) * 8 + evaluation and 1 <= evaluation <= EPISODE
    assert outcome.physics_steps == 30 * outcome.steps


@pytest.mark.parametrize("task", ["Catcher-v0", "BidirectionalWalker-v0"])
def test_tasks_drawing_from_pythons_random_replay_from_their_seed_and_leave_it_alone(task):
    """Catcher-v0's package offset and BidirectionalWalker-v0's goals come from the env's own stream."""
    problem = EvogymProblem(task=task)
    design = problem.sample_design(np.random.default_rng(0))

    def first_observations(seed):
        env = problem.make_env(design)
        random.seed(123)
        outside = random.getstate()
        observations = [env.reset(seed=seed)[0]]
        random.random()  # whatever else the process draws does not reach the env
        observations += [env.reset(seed=seed)[0], env.reset()[0]]
        env.close()
        random.setstate(outside)
        return observations

    random.seed(123)
    state = random.getstate()
    one, again = first_observations(1), first_observations(1)
    assert random.getstate() == state
    for a, b in zip(one, again):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(one[0], one[1])  # the same seed, the same draw
    seeds = [first_observations(seed)[0] for seed in range(2, 8)]
    assert any(not np.array_equal(one[0], other) for other in seeds)  # the seed draws, not a constant


def test_an_unstable_step_is_flagged_on_any_task_and_a_goal_is_not():
    problem = EvogymProblem(task="UpStepper-v0")
    design = {"body": [[3] * 5 for _ in range(5)]}
    env = problem.make_env(design)
    env.reset(seed=0)
    env.unwrapped.sim.translate_object(0, -0.3, "robot")  # into the ground: the simulator gives up at once
    _, reward, terminated, _, info = env.step(np.ones(env.action_space.shape))
    assert terminated and info["unstable"] is True and reward < -2
    env.reset(seed=0)
    env.unwrapped.sim.translate_object(0, 5.0, "robot")  # far above the steps: falling is no instability
    _, _, terminated, _, info = env.step(np.ones(env.action_space.shape))
    assert "unstable" not in info or info["unstable"] is False
    env.close()


def test_body_shape_sets_the_grid_the_ga_designs_and_the_env_takes():
    problem = EvogymProblem(task="Climber-v0", body_shape=[6, 4])
    rng = np.random.default_rng(0)
    design = problem.sample_design(rng)
    assert np.asarray(design["body"]).shape == (6, 4)
    child = problem.mutate(design, rng)
    assert np.asarray(child["body"]).shape == (6, 4)
    env = problem.make_env(child)
    observation, _ = env.reset(seed=0)
    assert observation.shape == env.observation_space.shape
    env.close()
    with pytest.raises(InvalidDesign, match="body must be 6x4 voxels"):
        problem.validate({"body": [[3] * 5 for _ in range(5)]})


@pytest.mark.parametrize(
    "params, message",
    [
        (
            {"task": "Pusher-v5"},
            r"problem_params\.task: unknown task 'Pusher-v5'; known: 'Walker-v0', 'BridgeWalker-v0'",
        ),
        ({"task": 3}, r"problem_params\.task: unknown task 3"),
        ({"body_shape": [5]}, r"problem_params\.body_shape\.1: Field required"),
        ({"body_shape": [0, 5]}, r"problem_params\.body_shape\.0: Input should be greater than or equal to 1"),
        ({"body_shape": [5.0, 5]}, r"problem_params\.body_shape\.0: Input should be a valid integer"),
        (
            {"task": "Climber-v0", "body_shape": [4, 6]},
            r"problem_params\.body_shape: a 4x6 body does not fit Climber-v0's start \(cannot add object robot",
        ),
    ],
)
def test_a_bad_task_or_body_shape_is_refused_at_the_door_naming_the_field(params, message):
    with pytest.raises(ValueError, match=message):
        validate({**SPEC, "problem_params": {**SPEC["problem_params"], **params}})


def test_a_task_env_renders_every_object_headless():
    env = make_task_env("Carrier-v0", np.array([[3] * 5 for _ in range(5)]), render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (320, 480, 3) and frame.dtype == np.uint8


SPEC = {
    "name": "evogym-default-task",
    "problem": "evogym",
    "total_steps": 1200,
    "seeds": 1,
    "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
    "problem_params": {"quantity": 1, "length": 16},
    "search_params": {"population": 3},
}


def test_a_spec_naming_the_studys_task_writes_the_rows_of_one_that_does_not(tmp_path):
    plain = in_process_rows(SPEC, tmp_path / "plain")
    named = {**SPEC, "problem_params": {**SPEC["problem_params"], "task": "Walker-v0"}}
    pd.testing.assert_frame_equal(plain, in_process_rows(named, tmp_path / "named"))
    assert len(plain) >= 2 and not plain["failed"].any()


def test_another_task_runs_end_to_end(tmp_path):
    rows = in_process_rows(
        {**SPEC, "name": "evogym-upstepper", "problem_params": {**SPEC["problem_params"], "task": "UpStepper-v0"}},
        tmp_path / "upstepper",
    )
    assert len(rows) >= 2 and np.isfinite(rows["fitness"]).all()
    # every evaluation episode at most UpStepper-v0's 600 steps, beyond Walker-v0's 500 cap
    assert ((rows["steps"] - 2 * 16 >= 1) & (rows["steps"] - 2 * 16 <= 600)).all()
