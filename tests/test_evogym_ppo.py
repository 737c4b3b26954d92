"""The PPO learner on real Walker-v0: the study's schedule and settings, exact step accounting,
reproducibility, a longer training replaying a shorter one, replay of a controller, bad input.

Trainings here are a few updates long (Walker-v0 steps at a few hundred per
second); each deterministic evaluation episode is 500 steps unless the
simulator ends it, or 20 on :class:`ShortWalker`, whose episodes finish fast
enough for the study's evaluation rule (two finished training episodes).

The study's code cited below is other_repos/evogym/examples/ppo/ (run.py,
arguments.py) and its externals/pytorch_a2c_ppo_acktr_gail/a2c_ppo_acktr/.
"""

from __future__ import annotations

import base64
import functools
import io

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO as SB3PPO
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from coopt.envs.base import InvalidDesign
from coopt.envs.evogym.problem import EvogymProblem
from coopt.workers.actor import Trainer
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import TrainingOutcome, TrainingProgress
from coopt.workers.learners.ppo import (
    PPO,
    _Actor,
    _Normaliser,
    _restore,
    _TimeLimitIsTerminal,
    _update_with_row,
    replay,
)
from coopt.workers.protocol import Task

PROBLEM = EvogymProblem()
WALKER = {"body": [[0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [2, 1, 1, 1, 2], [4, 0, 0, 0, 4], [4, 0, 0, 0, 4]]}
BLOCK = {"body": [[3] * 5 for _ in range(5)]}


def train(learner: PPO, problem, design, quantity: int, length: int, seed: int, resume=None, stop=None):
    items = list(learner.train(problem, design, quantity, length, seed, resume=resume, stop=stop))
    assert all(isinstance(i, TrainingProgress) for i in items[:-1]) and isinstance(items[-1], TrainingOutcome)
    return items


class ShortWalker(EvogymProblem):
    """Walker-v0 with 20-step episodes, so training episodes finish within a few short rollouts."""

    episode_cap = 20

    def make_env(self, design):
        return gym.wrappers.TimeLimit(super().make_env(design), max_episode_steps=self.episode_cap)


SHORT = ShortWalker()


@pytest.fixture(scope="module")
def two_updates():
    """quantity 2 of 16-step rollouts: updates 0, 1 and 2, then the one evaluation (no training episode ended)."""
    return train(PPO(), PROBLEM, WALKER, 2, 16, seed=7)


def test_quantity_n_is_n_plus_1_rollouts_and_a_training_without_due_evaluation_is_evaluated_at_its_end(
    two_updates,
):
    # run.py:128, 204: update j = 0, 1, ... and the loop returns once quantity <= j, after update j = quantity.
    # Its evaluations need 2 finished training episodes (run.py:184); none finished in 48 steps of a 500-step
    # episode, so the study would score -inf: coopt evaluates once after the last update instead.
    (progress, outcome) = two_updates
    assert progress.steps == outcome.steps == (2 + 1) * 16 + 500
    assert outcome.controller["updates"] == 3
    assert outcome.physics_steps == 30 * outcome.steps
    assert not outcome.failed and np.isfinite(outcome.fitness)


def test_evaluations_follow_the_studys_rule_and_steps_are_charged_exactly():
    # run.py:184-185: after update j when j % eval_interval == 0 and more than one training episode has ended;
    # every training and evaluation step is charged (run.py:148, evaluate.py:48).
    items = train(PPO(eval_interval=2), SHORT, WALKER, 6, 16, seed=1)
    *progress, outcome = items
    # j = 0: 16 steps, no 20-step episode ended yet; j = 2, 4, 6: 48, 80, 112 steps, at least 2 ended
    assert [p.steps for p in progress] == [3 * 16 + 20, 5 * 16 + 40, 7 * 16 + 60]
    assert outcome.steps == 7 * 16 + 3 * 20 <= PPO(eval_interval=2).allowance(SHORT, 6, 16) == 7 * 16 + 4 * 20
    assert outcome.controller["updates"] in (3, 5, 7)
    assert outcome.fitness == max(p.best_fitness for p in progress) == progress[-1].best_fitness


def test_allowance_is_the_studys_budget_per_design():
    # quantity 1000 of 128 steps: 1001 rollouts and evaluations after updates 0, 50, ..., 1000 at most
    assert PPO().evaluations(1000) == 21 and PPO().evaluations(3) == 1 and PPO().evaluations(101) == 3
    assert PPO().allowance(PROBLEM, 1000, 128) == 1001 * 128 + 21 * 500


def test_same_seed_same_result_and_other_seed_other_policy(two_updates):
    again = train(PPO(), PROBLEM, WALKER, 2, 16, seed=7)
    assert again == two_updates
    other = train(PPO(), PROBLEM, WALKER, 2, 16, seed=8)[-1]
    assert other.controller["policy"] != two_updates[-1].controller["policy"]


class Watched(PPO):
    """The real learner, keeping a handle on its SB3 model so a test can read the policy mid-training."""

    def _model(self, venv, length, seed):
        self.model = super()._model(venv, length, seed)
        return self.model


def snapshots(quantity: int, **params):
    """(progress, policy weights, observation means) at each evaluation of a ShortWalker training with seed 3."""
    learner = Watched(eval_interval=2, **params)
    out = []
    for item in learner.train(SHORT, WALKER, quantity, 16, seed=3):
        if isinstance(item, TrainingProgress):
            weights = {k: v.clone() for k, v in learner.model.policy.state_dict().items()}
            out.append((item, weights, learner.model.get_vec_normalize_env().obs_rms.mean.copy()))
    return out


def same(a, b) -> bool:
    (p, w, m), (q, v, n) = a, b
    return p == q and all(torch.equal(w[k], v[k]) for k in w) and np.array_equal(m, n)


def test_a_longer_training_with_the_same_seed_replays_the_shorter_and_continues_it():
    # The retrain uses the search training's seed (the study's: torch seed args.seed, run.py:61, for both
    # run_ppo calls of ga/run.py:191, 201), so quantity 8 must pass through quantity 4's states exactly.
    short, long = snapshots(4), snapshots(8)
    assert len(short) == 2 and len(long) == 4  # evaluations after updates j = 2, 4 (and 6, 8)
    assert all(same(a, b) for a, b in zip(short, long))
    assert long[-1][0].steps > short[-1][0].steps
    # a schedule that depends on quantity would break it: the rate at update 2 differs (1 - 2/4 vs 1 - 2/8)
    short, long = snapshots(4, lr_decay_updates=4), snapshots(8, lr_decay_updates=8)
    assert not same(short[0], long[0])


def test_a_promotion_continues_the_training_and_is_charged_only_its_new_steps():
    # successive halving's promotion (issue 13): weights, Adam's moments, normaliser and counters go on
    learner = Watched(eval_interval=2)
    first = train(learner, SHORT, WALKER, 2, 16, seed=3)[-1]
    weights = {k: v.clone() for k, v in learner.model.policy.state_dict().items()}
    adam = learner.model.policy.optimizer.state_dict()["state"]
    state = first.resume
    assert state["updates"] == 2 and state["num_timesteps"] == 3 * 16 and state["controller"] == first.controller

    venv = VecNormalize(DummyVecEnv([lambda: SHORT.make_env(WALKER)]))
    restored = PPO()._model(venv, 16, seed=99)
    _restore(restored, venv, state)
    assert all(torch.equal(weights[k], v) for k, v in restored.policy.state_dict().items())
    restored_adam = restored.policy.optimizer.state_dict()["state"]
    assert all(torch.equal(adam[i]["exp_avg"], restored_adam[i]["exp_avg"]) for i in adam)
    assert np.array_equal(venv.obs_rms.mean, state["obs_rms"]["mean"]) and restored.num_timesteps == 48
    venv.close()

    items = train(learner, SHORT, WALKER, 6, 16, seed=3, resume=state)
    resumed = items[-1]
    # updates 3..6 (4 rollouts) and the evaluations after updates 4 and 6, at most 20 steps each
    assert 4 * 16 < resumed.steps <= 4 * 16 + 2 * SHORT.episode_cap
    assert resumed.steps <= learner.allowance(SHORT, 6, 16) - learner.allowance(SHORT, 2, 16)
    assert resumed.fitness >= first.fitness  # the best evaluation so far carries over
    assert resumed.resume["updates"] == 6 and resumed.resume["num_timesteps"] == 7 * 16
    assert train(learner, SHORT, WALKER, 6, 16, seed=3, resume=state) == items  # deterministic
    with pytest.raises(ValueError, match="does not continue"):
        train(learner, SHORT, WALKER, 2, 16, seed=3, resume=state)


def test_a_stop_ends_the_training_after_the_evaluation_it_names():
    # early stopping (issue 13) checks PPO at its evaluations, after updates 2, 4, 6 here
    whole = train(PPO(eval_interval=2), SHORT, WALKER, 6, 16, seed=3)[-1]
    never = train(PPO(eval_interval=2), SHORT, WALKER, 6, 16, seed=3, stop=lambda p: False)[-1]
    assert (never.fitness, never.steps, never.stopped_early) == (whole.fitness, whole.steps, False)
    assert len(never.curve) == 3 and never.curve[-1] == (never.steps, never.fitness)
    first = never.curve[0]
    stopped = train(PPO(eval_interval=2), SHORT, WALKER, 6, 16, seed=3, stop=lambda p: p.steps >= first[0])[-1]
    assert stopped.stopped_early and (stopped.steps, stopped.fitness) == first and stopped.curve == [first]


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


def rates(learner: PPO, length: int) -> list[float]:
    """The learning rate of updates j = 1 and j = 3, trained in two chunks as train() runs between evaluations."""
    venv = VecNormalize(DummyVecEnv([lambda: PROBLEM.make_env(WALKER)]))
    model = learner._model(venv, length=length, seed=0)
    out = []
    for _ in range(2):
        model.learn(2 * length, reset_num_timesteps=False, log_interval=None)
        out.append(model.policy.optimizer.param_groups[0]["lr"])
    venv.close()
    return out


def test_learning_rate_decays_over_the_studys_horizon_whatever_the_quantity():
    # run.py:119-120, 133-135 and ppo/utils.py:48-52: update j runs at lr (1 - j / num_updates) with
    # num_updates = num_env_steps (10e6, arguments.py:124) // num_steps (the length), 78,125 at 128 steps
    assert PPO().decay_horizon(128) == 78_125 and PPO().decay_horizon(16) == 625_000
    assert rates(PPO(), 16) == pytest.approx([2.5e-4 * (1 - 1 / 625_000), 2.5e-4 * (1 - 3 / 625_000)], rel=1e-12)
    # lr_decay_updates = quantity: the rate falls to 0 at the end of the training (coopt's former schedule)
    assert rates(PPO(lr_decay_updates=4), 16) == pytest.approx([2.5e-4 * 0.75, 2.5e-4 * 0.25])


def test_initial_heads_and_value_loss_weight_are_the_studys():
    # distributions.py:80-83: the action mean's layer is orthogonal with gain 1 (SB3: 0.01); model.py:205-216:
    # the value head with gain sqrt(2) (SB3: 1); algo/ppo.py:74-80 weighs 0.5 x squared error by
    # value_loss_coef 0.5 (arguments.py:62), i.e. SB3's vf_coef 0.25.
    venv = VecNormalize(DummyVecEnv([lambda: PROBLEM.make_env(WALKER)]))
    model = PPO()._model(venv, length=16, seed=0)
    venv.close()
    action, value = model.policy.action_net, model.policy.value_net
    weight = action.weight.detach().numpy()
    np.testing.assert_allclose(weight @ weight.T, np.eye(action.out_features), atol=1e-5)
    assert float(value.weight.detach().norm()) == pytest.approx(np.sqrt(2), rel=1e-5)
    assert not action.bias.any() and not value.bias.any()
    assert model.vf_coef == 0.25


def test_the_time_limit_ends_a_training_episode_as_terminal():
    # run.py:175-176 with use_proper_time_limits False (arguments.py:144-146): no bootstrap at the cap
    env = _TimeLimitIsTerminal(SHORT.make_env(WALKER))
    env.reset(seed=0)
    ends = [env.step(np.ones(env.action_space.shape))[2:4] for _ in range(SHORT.episode_cap)]
    env.close()
    assert ends[:-1] == [(False, False)] * (SHORT.episode_cap - 1) and ends[-1] == (True, False)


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
    # every training episode ends at once, so the evaluation after update 0 is due; it ends on its first step
    assert outcome.steps == (1 + 1) * 16 + 1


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
        task_id="t",
        run_id="r",
        problem="evogym",
        problem_params={},
        learner="ppo",
        learner_params={},
        phase="search",
        design_id=0,
        design={"body": [[9] * 5] * 5},
        quantity=1,
        length=16,
        allowance=516,
        seed=0,
    )
    (result,) = list(Trainer("w").train(task))
    assert result.failed and result.steps == 0
    assert "InvalidDesign: body[0][0] is 9; voxel types are" in result.failure_reason


@pytest.mark.parametrize(
    "params, message",
    [
        ({"clip_range": 0}, "clip_range"),
        ({"eval_interval": 0}, "eval_interval"),
        ({"gamma": 1.5}, "gamma"),
        ({"normalize_reward": "yes"}, "normalize_reward"),
        ({"lr_decay_updates": 0}, "lr_decay_updates"),
        ({"lr_decay_updates": 7.5}, "lr_decay_updates"),
        ({"lr_decay_updates": True}, "lr_decay_updates"),
    ],
)
def test_learner_params_are_checked_by_name(params, message):
    with pytest.raises(ValueError, match=f"^learner_params.{message}: "):
        make_learner("ppo", params)


class SB3Reference(PPO):
    """The learner on SB3's own rollout and update, the reference its direct ones reproduce."""

    def _model(self, venv, length, seed):
        model = super()._model(venv, length, seed)
        model.collect_rollouts = functools.partial(OnPolicyAlgorithm.collect_rollouts, model)
        model.train = functools.partial(SB3PPO.train, model)
        return model


@pytest.mark.parametrize(
    "problem, design, params",
    [(SHORT, WALKER, {}), (SHORT, WALKER, {"normalize_reward": False}), (SunkenWalker(), BLOCK, {})],
    ids=["episodes-end-in-rollouts", "observations-only", "unstable-at-once"],
)
def test_the_direct_ppo_is_sb3s_ppo(problem, design, params):
    # _DirectPPO computes SB3's collect_rollouts and PPO.train op for op: the same training bit for bit (weights,
    # Adam's moments, normaliser, finished episodes, evaluations) from the same draws of torch's and numpy's
    # generators, through 20-step episodes that end and reset inside 16-step rollouts, and through a simulator
    # that goes unstable on every step
    runs = []
    for learner in (PPO(eval_interval=2, **params), SB3Reference(eval_interval=2, **params)):
        items = train(learner, problem, design, 6, 16, seed=5)
        numpy_state = np.random.get_state(legacy=False)["state"]
        runs.append((items, torch.get_rng_state(), numpy_state["key"], numpy_state["pos"]))
    (direct, torch_rng, numpy_key, numpy_pos), (reference, *reference_rngs) = runs
    assert direct == reference and direct[-1].resume is not None
    assert torch.equal(torch_rng, reference_rngs[0])
    assert np.array_equal(numpy_key, reference_rngs[1]) and numpy_pos == reference_rngs[2]


def test_the_one_row_statistics_update_is_running_mean_stds():
    # VecNormalize's statistics see one row per step; _update_with_row skips np.mean and np.var but not their values,
    # including rows that are not finite (the mean and variance become inf or NaN exactly as SB3's)
    rows = np.array([[0.5, -2.0, 0.0], [1e300, -0.0, np.inf], [3.0, np.nan, -np.inf], [-1.5, 2.0, 4.0]])
    for shape, batches in (((3,), rows[:, None, :]), ((), rows[:, :1])):
        direct, reference = RunningMeanStd(shape=shape), RunningMeanStd(shape=shape)
        for batch in batches:
            with np.errstate(invalid="ignore", over="ignore"):
                _update_with_row(direct, batch)
                reference.update(batch)
            np.testing.assert_array_equal(direct.mean, reference.mean)
            np.testing.assert_array_equal(direct.var, reference.var)
            assert direct.count == reference.count


def test_a_training_env_that_truncates_is_refused():
    # the direct rollout has no bootstrap of truncated episodes: the learner ends time limits as terminal
    venv = VecNormalize(DummyVecEnv([lambda: SHORT.make_env(WALKER)]))
    model = PPO()._model(venv, 16, seed=0)
    with pytest.raises(RuntimeError, match="_TimeLimitIsTerminal"):
        model.learn(32, log_interval=None)
    venv.close()
