"""The MPPI learner on RoboGrammar robots: exact step accounting, reproducible, better than standing still."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopt.envs.robogrammar import designs
from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import TrainingOutcome, TrainingProgress
from coopt.workers.learners.mppi import MPPI
from tests.fakes import VectorProblem

WALKER = {"rules": designs.SHORT_LEGS}


@pytest.fixture(scope="module")
def problem() -> RoboGrammarProblem:
    return RoboGrammarProblem()


def train(problem, learner, quantity, length, seed=0, design=WALKER):
    items = list(learner.train(problem, design, quantity, length, seed))
    assert all(isinstance(i, TrainingProgress) for i in items[:-1])
    assert isinstance(items[-1], TrainingOutcome)
    return items


def test_charges_samples_times_control_steps_and_counts_every_physics_step(problem):
    learner = MPPI(first_samples=8, horizon=4)
    *progress, outcome = train(problem, learner, quantity=4, length=20)
    assert outcome.steps == 4 * 20 == learner.allowance(problem, 4, 20)
    # first update 8 x 4 x 16, then per control step 4 x 4 x 16 planning + 16 executed
    assert outcome.physics_steps == 8 * 4 * 16 + 20 * (4 * 4 * 16 + 16)
    assert [p.steps for p in progress] == [4 * 16]
    assert len(outcome.controller["inputs"]) == 20 and len(outcome.controller["inputs"][0]) == 4
    charged = MPPI(first_samples=8, horizon=4, charge_first_update=True)
    assert charged.allowance(problem, 4, 20) == 88 == train(problem, charged, 4, 20)[-1].steps


def test_default_allowance_is_the_studys_8192_steps(problem):
    assert MPPI().allowance(problem, problem.default_quantity, problem.default_length) == 8192


def test_same_seed_same_result_with_any_number_of_threads(problem):
    one = train(problem, MPPI(first_samples=8, horizon=4), 6, 6, seed=3)[-1]
    assert one == train(problem, MPPI(first_samples=8, horizon=4), 6, 6, seed=3)[-1]
    assert one == train(problem, MPPI(first_samples=8, horizon=4, threads=2), 6, 6, seed=3)[-1]
    assert one.controller != train(problem, MPPI(first_samples=8, horizon=4), 6, 6, seed=4)[-1].controller


def test_a_longer_training_with_the_same_seed_replays_the_shorter_one_and_continues_it(problem):
    # the study retrains with the search training's seed (design_search.py@94245f4:195, simulate(robot,
    # task, opt_seed, ...)) and the length knob only ends the control loop earlier (:143, for j in
    # range(task.episode_len)), so a retrain at full length repeats the reduced training's control
    # steps exactly, then goes on
    learner = MPPI(first_samples=8, horizon=4)
    short = train(problem, learner, quantity=4, length=8, seed=5)[-1]
    long = train(problem, learner, quantity=4, length=16, seed=5)[-1]
    assert long.controller["inputs"][:8] == short.controller["inputs"]
    assert long.controller["inputs"][8:] != long.controller["inputs"][:8]
    assert problem.replay(WALKER, np.array(long.controller["inputs"][:8])).fitness == short.fitness
    assert (short.steps, long.steps) == (4 * 8, 4 * 16)


def test_beats_standing_still_and_its_controller_replays_to_its_fitness(problem):
    outcome = train(problem, MPPI(first_samples=16), quantity=16, length=24, seed=1)[-1]
    still = problem.replay(WALKER, np.zeros((24, 4)))
    assert not outcome.failed
    assert outcome.fitness > still.fitness + 0.01
    assert problem.replay(WALKER, np.array(outcome.controller["inputs"])).fitness == outcome.fitness


def test_a_robot_without_joints_is_simulated_passively(problem):
    block = {"rules": ["make_robot", "make_body_without_legs", "end_head", "end_tail"]}
    outcome = train(problem, MPPI(first_samples=4, horizon=2), quantity=2, length=3, design=block)[-1]
    assert outcome.controller["inputs"] == [[], [], []] and outcome.steps == 6
    assert (
        problem.replay(block, np.array(outcome.controller["inputs"])).fitness == outcome.fitness == pytest.approx(4.0)
    )


def test_results_above_the_bound_are_flagged_and_scored_with_the_penalty():
    strict = RoboGrammarProblem(result_bound=3.0)  # standing still already scores 4
    outcome = train(strict, MPPI(first_samples=4, horizon=2), quantity=2, length=3)[-1]
    assert outcome.failed and "instability" in outcome.failure_reason
    assert outcome.fitness == strict.failure_fitness and outcome.steps == 6
    # the study's choice: simulate() logs the result as the design's fitness (design_search.py@94245f4:186)
    # and only get_result() rejects it for the search (:290)
    keeping = RoboGrammarProblem(result_bound=3.0, above_bound="keep")
    kept = train(keeping, MPPI(first_samples=4, horizon=2), quantity=2, length=3)[-1]
    assert kept.failed and "kept" in kept.failure_reason
    assert kept.fitness > 3.0 and kept.fitness == keeping.replay(WALKER, np.array(kept.controller["inputs"])).fitness


class Exploding(RoboGrammarProblem):
    """The real robot, launched at an absurd speed: the simulation diverges at once."""

    def rollout_model(self, design):
        view = super().rollout_model(design)
        state = view.initial_state.copy()
        state[1 + view.model.nq] = 1e300
        return dataclasses.replace(view, initial_state=state)


def test_a_diverging_simulation_stops_the_training_and_is_flagged(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the divergence to MUJOCO_LOG.TXT in the working directory
    problem = Exploding()
    outcome = train(problem, MPPI(first_samples=4, horizon=2), quantity=2, length=10)[-1]
    assert outcome.failed and "diverged" in outcome.failure_reason and "control step 1" in outcome.failure_reason
    assert outcome.fitness == problem.failure_fitness
    assert outcome.steps == 2 <= MPPI(first_samples=4, horizon=2).allowance(problem, 2, 10)


def test_bad_params_and_problems_without_a_model_view_are_refused():
    with pytest.raises(ValueError, match="^learner_params.threads: Input should be greater than or equal to 1$"):
        make_learner("mppi", {"threads": 0})
    with pytest.raises(ValueError, match="^learner_params.horizon: Input should be greater than or equal to 2$"):
        make_learner("mppi", {"horizon": 1})
    with pytest.raises(ValueError, match="learner_params"):
        make_learner("mppi", {"samples": 3})
    with pytest.raises(TypeError, match="rollout_model"):
        list(MPPI().train(VectorProblem(), {"genes": [0.5] * 3}, 2, 2, 0))
