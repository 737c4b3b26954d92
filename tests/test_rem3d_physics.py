"""rem3d episodes in pybullet: sanity of the physics, servos, determinism and failure flags.

Episodes are 240-480 steps (1-2 s) to keep the suite fast.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from coopt.envs.rem3d.assembly import SERVO_LIMIT, SERVO_MAX_VELOCITY
from coopt.envs.rem3d.controller import joint_targets
from coopt.envs.rem3d.episode import run_episode
from coopt.envs.rem3d.problem import Rem3DProblem
from coopt.envs.rem3d.world import DT

LENGTH = 480


def module(kind: str, rotation: int = 0, **children):
    return {"module": kind, "rotation": rotation, "children": children}


# Two servos in a row, the second turned a quarter: one bends sideways, one up and down.
SNAKE = module("servo", 0, front=module("servo", 1))
# A cube with four servo legs and a servo tail.
CRAWLER = module(
    "rect",
    left=module("servo", front=module("rect")),
    right=module("servo", front=module("rect")),
    front=module("servo", 1, front=module("servo")),
)
# Both servos at full amplitude, 1.64 rad/s, the second's phase value 2 pi / 4 (an angle of pi^2).
WAVE = np.array([1.0, 0.5, 0.8, 0.5, 1.0, 0.5, 0.8, 0.625])


@pytest.fixture(scope="module")
def problem() -> Rem3DProblem:
    return Rem3DProblem()


def still(n_joints: int, rng: np.random.Generator) -> np.ndarray:
    """Zero amplitude and zero offset; frequency and phase anything."""
    params = rng.uniform(0.0, 1.0, (n_joints, 4))
    params[:, :2] = 0.5
    return params.ravel()


def study_wave(params: np.ndarray, t: float) -> float:
    """The study's target, transcribed: modular_er/eval.py:235-249 (from_array_to_individual) scales the
    four numbers to amplitude and offset in [-1.57, 1.57], frequency in [0.2, 2.0] and phase in
    [-2 pi, 2 pi]; modular_er/control/wave.py:225-229 returns
    clip(amplitude * sin(t * frequency + phase * 2 pi) + offset, -1.57, 1.57)."""
    a, o, f, p = params
    amplitude, offset = -1.57 + 3.14 * a, -1.57 + 3.14 * o
    frequency, phase = 0.2 + 1.8 * f, -2 * math.pi + 4 * math.pi * p
    return min(max(amplitude * math.sin(t * frequency + phase * 2 * math.pi) + offset, -1.57), 1.57)


def test_controller_is_the_studys_wave():
    rng = np.random.default_rng(3)
    params = rng.uniform(0.0, 1.0, (3, 4))
    targets = joint_targets(params.ravel(), 3, 2400, DT, SERVO_LIMIT)
    assert targets.shape == (2400, 3)
    for k in (0, 1, 60, 777, 2399):  # step k is sent the target for t = k * dt (eval.py:403-405)
        for j in range(3):
            assert targets[k, j] == pytest.approx(study_wave(params[j], k * DT), abs=1e-12)


def test_controller_frequency_is_in_rad_per_second_and_phase_turns_twice_over():
    # 2.0 rad/s, no phase, no offset: 1.57 sin(0.5) at t = 0.25 s (with a 2 pi on the frequency it would be 0)
    fastest = joint_targets(np.array([1.0, 0.5, 1.0, 0.5]), 1, 61, DT, SERVO_LIMIT)
    assert fastest[60, 0] == pytest.approx(1.57 * math.sin(0.5))
    # phase value 1/4 (parameter (1/(8 pi) + 1) / 2): the sine starts at 2 pi / 4, i.e. at its top
    quarter = joint_targets(np.array([1.0, 0.5, 0.0, (1 / (8 * math.pi) + 1) / 2]), 1, 1, DT, SERVO_LIMIT)
    assert quarter[0, 0] == pytest.approx(1.57)
    # full amplitude and offset: clipped at the servo limit
    clipped = joint_targets(np.array([1.0, 1.0, 1.0, 0.625]), 1, 800, DT, SERVO_LIMIT)
    assert clipped.max() == SERVO_LIMIT and clipped.min() >= 0.0


def test_zero_amplitude_controllers_barely_move(problem):
    rng = np.random.default_rng(0)
    for design in (SNAKE, CRAWLER):
        result = problem.episode(design, still(len(problem.assemble(design).joints), rng), LENGTH, seed=0)
        assert not result.failed
        assert result.fitness < 1e-3


def test_a_travelling_wave_moves_the_snake(problem):
    moving = problem.episode(SNAKE, WAVE, LENGTH, seed=0)
    standing = problem.episode(SNAKE, still(2, np.random.default_rng(1)), LENGTH, seed=0)
    assert not moving.failed and (moving.steps, moving.physics_steps) == (LENGTH, LENGTH)
    assert moving.fitness > 0.01  # metres in 2 s: at 1.64 rad/s that is a third of a period
    assert moving.fitness > 100 * standing.fitness


def test_episodes_are_deterministic_across_resets_and_clients(problem):
    params = np.random.default_rng(2).uniform(0.0, 1.0, problem.n_params(CRAWLER))
    first = problem.episode(CRAWLER, params, 240, seed=0)
    problem.episode(SNAKE, WAVE, 240, seed=0)  # something else in between
    assert problem.episode(CRAWLER, params, 240, seed=5) == first
    assert Rem3DProblem().episode(CRAWLER, params, 240, seed=0) == first  # another pybullet client


def test_servo_speed_is_capped(problem):
    # A square wave from -1.57 to 1.57: the motor's force alone would turn it much faster.
    robot = problem.build_robot(SNAKE)
    targets = np.repeat(np.array([[-SERVO_LIMIT] * 2, [SERVO_LIMIT] * 2]), 60, axis=0)
    speeds = []
    for row in targets:
        pb.setJointMotorControlArray(
            robot.body,
            robot.joints,
            pb.POSITION_CONTROL,
            targetPositions=row.tolist(),
            forces=[1.8, 1.8],
            physicsClientId=robot.client,
        )
        pb.stepSimulation(physicsClientId=robot.client)
        speeds.extend(abs(s[1]) for s in pb.getJointStates(robot.body, robot.joints, physicsClientId=robot.client))
    assert SERVO_MAX_VELOCITY * 0.9 < max(speeds) < SERVO_MAX_VELOCITY * 1.05


def test_a_genome_without_servos_costs_nothing(problem):
    # modular_er/eval.py:276-280: no servo in the genome, no simulation, fitness 0
    design = module("rect", front=module("rect"), top=module("rect"))
    assert problem.n_params(design) == 0
    assert problem.episode(design, np.zeros(0), 4800, seed=0).__dict__ == {
        "fitness": 0.0,
        "steps": 0,
        "physics_steps": 0,
        "failed": False,
        "reason": None,
    }


def test_a_body_whose_servos_were_all_pruned_is_simulated_without_motors(problem):
    # eval.py:383-386 only skip an empty controller: the genome's servo (under the plane: a cube's
    # front on the root's front points down) keeps its row, the body is stepped with no motor.
    design = module("rect", front=module("rect", front=module("servo")))
    assert problem.n_params(design) == 4 and problem.assemble(design).rows == ()
    assert problem.complexity(design).value == 1  # eval.py:437-439 logs the genome's servos
    result = problem.episode(design, np.full(4, 0.9), LENGTH, seed=0)
    assert not result.failed and (result.steps, result.physics_steps) == (LENGTH, LENGTH)
    assert abs(result.fitness) < 1e-3  # nothing drives it


def test_fitness_is_progress_after_the_first_step(problem):
    # eval.py:388, 410-424: reward after the last step minus reward after the first (warm_up 0 s),
    # the reward being the root's XY distance from the origin (abstract_three.py:272-281).
    robot = problem.build_robot(SNAKE)
    rows = joint_targets(WAVE, 2, LENGTH, DT, SERVO_LIMIT)
    distances = []
    for row in rows:
        pb.setJointMotorControlArray(
            robot.body,
            robot.joints,
            pb.POSITION_CONTROL,
            targetPositions=row.tolist(),
            forces=[1.8, 1.8],
            physicsClientId=robot.client,
        )
        pb.stepSimulation(physicsClientId=robot.client)
        x, y, _ = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)[0]
        distances.append(float(np.linalg.norm([x, y, 0.0])))
    assert problem.episode(SNAKE, WAVE, LENGTH, seed=0).fitness == distances[-1] - distances[0]
    assert distances[0] != 0.0


def test_bad_params_are_refused(problem):
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        problem.episode(SNAKE, np.full(4, 0.5), LENGTH, seed=0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        problem.episode(SNAKE, np.full(8, 1.5), LENGTH, seed=0)
    with pytest.raises(ValueError, match="length"):
        problem.episode(SNAKE, WAVE, 0, seed=0)


@pytest.mark.parametrize(
    ("velocity", "reason"),
    [((0.0, 0.0, 30.0), "root speed"), ((math.nan, 0.0, 0.0), "not finite")],
)
def test_an_unstable_state_stops_the_episode_with_a_reason(problem, velocity, reason):
    robot = problem.build_robot(SNAKE)
    pb.resetBaseVelocity(robot.body, linearVelocity=velocity, physicsClientId=robot.client)
    rollout = run_episode(robot, joint_targets(WAVE, 2, LENGTH, DT, SERVO_LIMIT))
    assert rollout.steps == 1  # checked after the first step
    assert reason in rollout.unstable and math.isnan(rollout.progress)


def test_flying_off_is_unstable(problem):
    robot = problem.build_robot(SNAKE)
    pb.resetBasePositionAndOrientation(robot.body, (0.0, 0.0, 50.0), (0.0, 0.0, 0.0, 1.0), physicsClientId=robot.client)
    rollout = run_episode(robot, joint_targets(WAVE, 2, LENGTH, DT, SERVO_LIMIT))
    assert "flew off" in rollout.unstable and rollout.steps == 1


def test_self_collision_stops_a_servo_swinging_into_its_own_body(problem):
    # The front servo swings about the vertical through its body (0.081 m out). In the body
    # placement (gym_rem/utils/body.py:66) the cube on the front of the root's left cube sits
    # at (0.061, 0.061), flush against the servo's body: the servo is held. Without that cube
    # it reaches its target.
    free = module("rect", front=module("servo", front=module("rect")), left=module("rect"))
    held = module("rect", front=module("servo", front=module("rect")), left=module("rect", front=module("rect")))
    reached = {}
    for name, design in (("free", free), ("held", held)):
        robot = problem.build_robot(design)
        for _ in range(240):
            pb.setJointMotorControlArray(
                robot.body,
                robot.joints,
                pb.POSITION_CONTROL,
                targetPositions=[SERVO_LIMIT],
                forces=[1.8],
                physicsClientId=robot.client,
            )
            pb.stepSimulation(physicsClientId=robot.client)
        reached[name] = pb.getJointState(robot.body, robot.joints[0], physicsClientId=robot.client)[0]
        if name == "held":
            assert pb.getContactPoints(robot.body, robot.body, physicsClientId=robot.client)  # the body touches itself
    assert reached["free"] > 1.5
    assert abs(reached["held"]) < 0.3
