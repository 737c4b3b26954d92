"""The PPO learner on real Walker-v0: exact step accounting, reproducibility, replay, bad input.

Trainings here are a few updates long (Walker-v0 steps at a few hundred per
second); each deterministic evaluation episode is 500 steps unless the
simulator ends it.
"""

from __future__ import annotations

import base64
import io

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from envs.base import InvalidDesign
from envs.evogym.problem import EvogymProblem
from workers.actor import Trainer
from workers.learners.base import TrainingOutcome, TrainingProgress
from workers.learners.ppo import PPO, _Actor, _Normaliser, replay
from workers.protocol import Task

PROBLEM = EvogymProblem()
WALKER = {"body": [[0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [2, 1, 1, 1, 2], [4, 0, 0, 0, 4], [4, 0, 0, 0, 4]]}
BLOCK = {"body": [[3] * 5 for _ in range(5)]}


def train(learner: PPO, problem, design, quantity: int, length: int, seed: int):
    items = list(learner.train(problem, design, quantity, length, seed))
    assert all(isinstance(i, TrainingProgress) for i in items[:-1]) and isinstance(items[-1], TrainingOutcome)
    return items


@pytest.fixture(scope="module")
def two_updates():
    """2 updates of the study's 128-step rollout, evaluated after each."""
    return train(PPO(eval_interval=1), PROBLEM, WALKER, 2, 128, seed=7)


def test_charges_exactly_k_rollouts_plus_its_evaluation_steps(two_updates):
    first, outcome = two_updates[0], two_updates[-1]
    assert len(two_updates) == 3  # one progress per evaluation, then the outcome
    first_eval = first.steps - 128
    second_eval = outcome.steps - first.steps - 128
    assert first_eval == second_eval == 500  # nothing ends these episodes early
    assert outcome.steps == 2 * 128 + 2 * 500 == PPO(eval_interval=1).allowance(PROBLEM, 2, 128)
    assert outcome.physics_steps == 30 * outcome.steps
    assert not outcome.failed and np.isfinite(outcome.fitness)


def test_allowance_is_the_studys_budget_per_design():
    assert PPO().evaluations(1000) == 20 and PPO().evaluations(3) == 1 and PPO().evaluations(101) == 3
    assert PPO().allowance(PROBLEM, 1000, 128) == 1000 * 128 + 20 * 500


def test_same_seed_same_result_and_other_seed_other_policy(two_updates):
    again = train(PPO(eval_interval=1), PROBLEM, WALKER, 2, 128, seed=7)
    assert again == two_updates
    other = train(PPO(eval_interval=1), PROBLEM, WALKER, 2, 128, seed=8)[-1]
    assert other.controller["policy"] != two_updates[-1].controller["policy"]


def test_the_stored_controller_replays_its_fitness(two_updates):
    outcome = two_updates[-1]
    assert outcome.fitness == max(p.best_fitness for p in two_updates[:-1])
    result = replay(PROBLEM, WALKER, outcome.controller)
    assert result.fitness == outcome.fitness == outcome.controller["evaluation_return"]
    assert result.steps == outcome.controller["evaluation_steps"] and result.physics_steps == 30 * result.steps


def test_evaluation_actions_are_predicts_deterministic_actions(two_updates):
    controller = two_updates[-1].controller
    policy = ActorCriticPolicy.load(io.BytesIO(base64.b64decode(controller["policy"])), device="cpu")
    normalise = _Normaliser.from_json(controller["normaliser"])
    act = _Actor(policy, normalise)
    for obs in np.random.default_rng(0).normal(0, 1, (20, policy.observation_space.shape[0])):
        expected, _ = policy.predict(normalise(obs), deterministic=True)
        np.testing.assert_array_equal(act(obs), expected)


def test_learning_rate_decays_linearly_over_updates_across_training_chunks():
    learner = PPO()
    venv = VecNormalize(DummyVecEnv([lambda: PROBLEM.make_env(WALKER)]))
    model = learner._model(venv, quantity=4, length=16, seed=0)
    rates = []
    for _ in range(2):  # two chunks of two updates, as train() runs between evaluations
        model.learn(2 * 16, reset_num_timesteps=False, log_interval=None)
        rates.append(model.policy.optimizer.param_groups[0]["lr"])
    venv.close()
    # update j of 4 runs at 2.5e-4 x (1 - j/4): the last update of each chunk is j = 1, then j = 3
    assert rates == pytest.approx([2.5e-4 * 0.75, 2.5e-4 * 0.25])


class SunkenWalker(EvogymProblem):
    """Walker-v0 with the robot pushed 0.3 into the ground at every reset: the simulator goes unstable at once."""

    def make_env(self, design):
        return _Sink(super().make_env(design))


class _Sink(gym.Wrapper):
    def reset(self, **kwargs):
        result = self.env.reset(**kwargs)
        self.env.unwrapped.sim.translate_object(0, -0.3, "robot")
        return result


def test_an_unstable_simulation_scores_evogyms_penalty_and_is_flagged():
    outcome = train(PPO(), SunkenWalker(), BLOCK, 1, 16, seed=0)[-1]
    assert outcome.fitness == pytest.approx(PROBLEM.failure_fitness, abs=0.01)  # -3 plus a step's movement
    assert outcome.failed and "unstable" in outcome.failure_reason
    assert outcome.steps == 16 + 1  # the evaluation episode ends on its first step


def test_reaching_the_goal_is_not_an_instability():
    env = PROBLEM.make_env(BLOCK)
    env.reset(seed=0)
    env.unwrapped.sim.translate_object(95, 0, "robot")  # past x = 9.9
    _, reward, terminated, _, info = env.step(np.ones(env.action_space.shape))
    env.close()
    assert terminated and reward == pytest.approx(1.0, abs=0.01) and info["unstable"] is False


def test_a_bad_body_is_an_error_naming_the_rule_before_any_step():
    disconnected = {"body": [[3, 0, 0, 0, 3]] + [[0] * 5] * 4}
    with pytest.raises(InvalidDesign, match="body is not connected"):
        next(PPO().train(PROBLEM, disconnected, 1, 16, seed=0))
    task = Task(
        task_id="t", run_id="r", problem="evogym", problem_params={}, learner="ppo", learner_params={},
        phase="search", design_id=0, design={"body": [[9] * 5] * 5}, quantity=1, length=16, allowance=516, seed=0,
    )
    (result,) = list(Trainer("w").train(task))
    assert result.failed and result.steps == 0
    assert "InvalidDesign: body[0][0] is 9; voxel types are" in result.failure_reason


@pytest.mark.parametrize(
    "params, message",
    [({"clip_range": 0}, "clip_range"), ({"eval_interval": 0}, "eval_interval"), ({"gamma": 1.5}, "gamma"),
     ({"normalize_reward": "yes"}, "normalize_reward")],
)
def test_learner_params_are_checked_by_name(params, message):
    with pytest.raises(ValueError, match=f"learner_params.{message}"):
        PPO(**params)
