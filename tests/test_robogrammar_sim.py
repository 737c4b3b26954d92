"""RoboGrammar robots in MuJoCo: placement, objective, joint-motor calibration, reproducible rollouts."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from coopt.envs.robogrammar import designs
from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.envs.robogrammar.simulation import MOTOR_KD, MOTOR_KP, MOTOR_TORQUE, TIMESTEP

OFF = mujoco.mjtDisableBit


@pytest.fixture(scope="module")
def problem() -> RoboGrammarProblem:
    return RoboGrammarProblem()


def roll(view, controls, state=None):
    state = view.initial_state if state is None else state
    states, _ = rollout.rollout(view.model, mujoco.MjData(view.model), state[None], controls[None])
    return states[0]


def lowest_point(robot) -> float:
    ends = np.array([robot.endpoints(i) for i in range(len(robot.links))])  # (links, 2, 3)
    return float((ends[..., 1] - np.array([link.radius for link in robot.links])[:, None]).min())


def test_robots_start_with_their_front_at_x0_and_lowest_point_on_the_floor(problem):
    snake = problem.robot({"rules": designs.SNAKE})
    assert lowest_point(snake) == pytest.approx(0.0, abs=1e-12)
    assert snake.positions[0][0] + 0.075 + 0.045 == pytest.approx(0.0)  # the base is in front, along +x
    assert snake.positions[:, 0].max() == snake.positions[0][0]
    # placement uses Bullet's box-shaped bounds of each capsule, a little low for tilted legs
    assert 0.0 < lowest_point(problem.robot({"rules": designs.QUADRUPED})) < 0.01


def test_objective_rewards_facing_forward_upright_and_forward_speed(problem):
    view = problem.rollout_model({"rules": designs.SNAKE})
    state = view.initial_state.copy()
    nq = view.model.nq
    assert view.rewards(state) == pytest.approx(4.0)  # turned 180 degrees about y, at rest
    state[1 + nq] = 0.5
    assert view.rewards(state) == pytest.approx(5.0)
    state[4:8] = (1.0, 0.0, 0.0, 0.0)  # facing backwards
    assert view.rewards(state) == pytest.approx(1.0)
    standing = view.rewards(roll(view, np.zeros((240, view.model.nu))))
    assert standing == pytest.approx(np.full(240, 4.0), abs=1e-3)


def test_a_joint_tracks_its_target_at_the_bullet_motor_rate(problem):
    view = problem.rollout_model({"rules": designs.SNAKE})
    view.model.opt.disableflags |= OFF.mjDSBL_GRAVITY | OFF.mjDSBL_CONTACT
    target, steps = 0.05, 120
    controls = np.zeros((steps, view.model.nu))
    controls[:, 0] = target
    angle = roll(view, controls)[:, 1 + 7]  # first hinge, after the base's 7 coordinates
    # Bullet's motor on an unloaded joint: v' = (1 - kd) v + kp / dt (q* - q), q' = q + dt v'
    q = v = 0.0
    bullet = []
    for _ in range(steps):
        v = (1 - MOTOR_KD) * v + MOTOR_KP / TIMESTEP * (target - q)
        q += TIMESTEP * v
        bullet.append(q)
    assert np.abs(angle - np.array(bullet)).max() < 0.05 * target
    assert target - angle[-1] == pytest.approx(target - bullet[-1], rel=0.1)  # ~0.21 s time constant


def test_joints_hold_their_pose_under_load_and_never_exceed_the_torque(problem):
    view = problem.rollout_model({"rules": designs.SHORT_LEGS})
    standing = roll(view, np.zeros((240, view.model.nu)))
    assert np.abs(standing[-1, 1 + 7 : 1 + view.model.nq]).max() < 0.02  # legs carry the body, rigid like Bullet's
    data = mujoco.MjData(view.model)
    data.ctrl[:] = 3.0  # far targets: the motors saturate
    forces = []
    for _ in range(60):
        mujoco.mj_step(view.model, data)
        forces.append(np.abs(data.actuator_force).max())
    assert max(forces) == pytest.approx(MOTOR_TORQUE)


def test_rolling_out_in_pieces_equals_rolling_out_at_once(problem):
    view = problem.rollout_model({"rules": designs.QUADRUPED})
    controls = np.random.default_rng(0).normal(0.0, 0.3, (64, view.model.nu))
    whole = roll(view, controls)
    first = roll(view, controls[:32])
    second = roll(view, controls[32:], state=first[-1])
    np.testing.assert_array_equal(whole, np.vstack([first, second]))


def test_replay_scores_an_open_loop_controller_and_flags_instability(problem):
    design = {"rules": designs.SHORT_LEGS}
    still = problem.replay(design, np.zeros((8, 4)))
    assert (still.steps, still.physics_steps, still.failed) == (8, 128, False)
    assert still.fitness == pytest.approx(4.0, abs=1e-3)
    strict = RoboGrammarProblem(result_bound=3.0).replay(design, np.zeros((8, 4)))
    assert strict.failed and strict.fitness == -10.0 and "instability" in strict.reason
    kept = RoboGrammarProblem(result_bound=3.0, above_bound="keep").replay(design, np.zeros((8, 4)))
    assert kept.failed and kept.fitness == still.fitness and "kept" in kept.reason
