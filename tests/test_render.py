"""Every problem's view renders (``render_mode="rgb_array"``): an H x W x 3 uint8 frame of the
current state, not blank, that changes as the robot moves; rendering leaves the episode as it is;
bad render modes and sizes are named; evogym's voxels (a robot's, a package's) are drawn through the
right point masses, on every evogym task."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import coopt
from coopt.envs.base import Design
from coopt.envs.evogym.design import connections
from coopt.envs.evogym.render import VOXEL, layout
from coopt.envs.registry import make_problem
from coopt.envs.rem2d.gym_env import Rem2DEnv
from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.envs.rem3d.arena import heightmap_path
from coopt.envs.robogrammar import render as robogrammar_render

# (problem, problem_params, steps to play): enough steps for every robot to move visibly
CASES = [
    ("rem2d", {"length": 60}, 60),
    ("rem2d", {"length": 60, "engine": "pymunk"}, 60),
    ("rem3d", {"length": 240}, 240),
    ("robogrammar", {"length": 12}, 12),
    pytest.param(
        "rem3d",
        {"length": 240, "task": "ModularRipple3D-v0"},  # the arena's ground drawn as a mesh, no part of the physics
        240,
        marks=pytest.mark.skipif(
            not heightmap_path("ModularRipple3D-v0").is_file(), reason="run scripts/fetch_gym_rem_heightmaps.py first"
        ),
    ),
    ("evogym", {}, 30),
    ("evogym", {"task": "Carrier-v0"}, 30),  # a package, drawn through its own points
    ("evogym", {"task": "BridgeWalker-v0"}, 30),  # a soft bridge of soft and fixed voxels
    ("evogym", {"task": "Climber-v0"}, 30),  # a chimney of fixed voxels
]
IDS = [
    "rem2d-box2d",
    "rem2d-pymunk",
    "rem3d",
    "robogrammar",
    "rem3d-ripple",
    "evogym",
    "evogym-carrier",
    "evogym-bridge",
    "evogym-climber",
]


def design_of(problem: str, params: dict) -> Design:
    instance = make_problem(problem, {k: v for k, v in params.items() if k != "length"})
    rng = np.random.default_rng(4)
    while True:
        design = instance.sample_design(rng)
        if problem == "rem3d" and instance.n_params(design) == 0:
            continue  # a genome without servos has no env
        if problem == "robogrammar" and instance.rollout_model(design).model.nu == 0:
            continue  # nothing moves it
        return design


def actions(env, steps: int) -> np.ndarray:
    """Big, changing actions: each actuator swings between the ends of its range."""
    low, high = env.action_space.low, env.action_space.high
    phase = np.arange(steps)[:, None] * 0.3 + np.arange(low.size)[None, :]
    return (low + high) / 2 + (high - low) / 2 * 0.9 * np.sin(phase)


def play(env, steps: int, render: bool):
    """Frames (if ``render``) after reset and after every step, the rewards and the last info."""
    env.reset(seed=0)
    frames = [env.render()] if render else []
    rewards, info = [], {}
    for action in actions(env, steps):
        _, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        if render:
            frames.append(env.render())
        if terminated or truncated:
            break
    return frames, rewards, info


@pytest.mark.parametrize("problem, params, steps", CASES, ids=IDS)
def test_frames_are_uint8_rgb_not_blank_and_change_as_the_robot_moves(problem, params, steps):
    env = coopt.make_env(problem, design_of(problem, params), render_mode="rgb_array", **params)
    frames, _, _ = play(env, steps, render=True)
    env.close()
    first, last = frames[0], frames[-1]
    for frame in (first, last):
        assert frame.dtype == np.uint8 and frame.shape == (320, 480, 3)
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 8  # a picture, not a blank or flat frame
    assert (first != last).any(axis=2).mean() > 0.002  # the robot (and the ground under the camera) moved
    assert env.metadata["render_fps"] > 0 and env.metadata["render_modes"] == ["rgb_array"]


@pytest.mark.parametrize("problem, params, steps", CASES, ids=IDS)
def test_rendering_leaves_the_episode_as_it_is(problem, params, steps):
    """The same actions give the same rewards and fitness bit for bit whether every step is drawn or not."""
    design = design_of(problem, params)
    _, drawn, drawn_info = play(coopt.make_env(problem, design, render_mode="rgb_array", **params), steps, True)
    _, plain, plain_info = play(coopt.make_env(problem, design, **params), steps, False)
    assert drawn == plain and drawn_info == plain_info


def test_render_size_is_the_frame_size_and_no_render_mode_renders_nothing():
    design = design_of("rem2d", {})
    env = coopt.make_env("rem2d", design, render_mode="rgb_array", render_size=(160, 96))
    env.reset()
    assert env.render().shape == (96, 160, 3)
    quiet = coopt.make_env("rem2d", design)
    quiet.reset()
    assert quiet.render_mode is None and quiet.render() is None


@pytest.mark.parametrize("problem", ["rem2d", "rem3d", "robogrammar", "evogym"])
def test_a_bad_render_mode_or_size_is_named(problem):
    design = design_of(problem, {})
    with pytest.raises(ValueError, match=r"render_mode: 'human' is not supported; it must be one of \['rgb_array'\]"):
        coopt.make_env(problem, design, render_mode="human")
    with pytest.raises(ValueError, match=r"render_size: must be \(width, height\) in pixels, each 16 to 4096"):
        coopt.make_env(problem, design, render_mode="rgb_array", render_size=(8, 8))


class SilentRem2D(Rem2DProblem):
    """A plug-in whose Gymnasium view takes no render arguments."""

    def make_env(self, design: Design, length: int) -> Rem2DEnv:
        return Rem2DEnv(self, design, length)


def test_a_view_that_does_not_render_says_so():
    design = design_of("rem2d", {})
    assert coopt.make_env(f"{__name__}:SilentRem2D", design).render_mode is None
    with pytest.raises(ValueError, match="render_mode: problem .*SilentRem2D's Gymnasium view does not render"):
        coopt.make_env(f"{__name__}:SilentRem2D", design, render_mode="rgb_array")


def assert_corners_at_rest(points: np.ndarray, body: np.ndarray, links: np.ndarray) -> None:
    """Each voxel's corners, as :func:`layout` numbers an object's ``points``, stand at that voxel's corners."""
    voxels = layout(body, links)
    assert 1 + max(max(corners) for corners, _ in voxels.values()) == points.shape[1]
    rows, columns = np.nonzero(body)
    left, top = points[0].min() - columns.min() * VOXEL, points[1].max() + rows.min() * VOXEL
    for (row, column), (corners, _) in voxels.items():
        rest = np.array([[column, -row], [column + 1, -row], [column + 1, -row - 1], [column, -row - 1]])
        np.testing.assert_allclose(points[:, list(corners)].T, rest * VOXEL + [left, top], atol=1e-9)


def test_evogym_voxels_are_drawn_through_their_own_corner_points():
    """Each voxel's four corners, as :func:`layout` numbers the robot's points, stand where that
    voxel's corners are at rest, for sampled bodies of every shape."""
    problem = make_problem("evogym", {})
    rng = np.random.default_rng(0)
    for _ in range(60):
        design = problem.sample_design(rng)
        body = np.asarray(design["body"])
        env = coopt.make_env("evogym", design)
        env.reset(seed=0)
        sim = env.unwrapped
        points = sim.object_pos_at_time(sim.get_time(), "robot")
        assert_corners_at_rest(points, body, connections(body))
        env.close()


def test_evogym_objects_are_drawn_through_their_own_corner_points():
    """A task's other objects (Carrier-v0's package, BridgeWalker-v0's bridge) too: each voxel's corners,
    as :func:`layout` numbers the object's points, stand where that voxel's corners are at rest."""
    for task, name in (("Carrier-v0", "package"), ("BridgeWalker-v0", "new_object_2")):
        problem = make_problem("evogym", {"task": task})
        env = coopt.make_env("evogym", problem.sample_design(np.random.default_rng(0)), task=task)
        env.reset(seed=0)
        sim = env.unwrapped
        obj = sim.world.objects[name]
        body = obj.get_structure()
        points = sim.object_pos_at_time(sim.get_time(), name)
        assert_corners_at_rest(points, body, obj.get_connections())
        env.close()


def test_robogrammar_renders_with_osmesa_by_default_and_with_egl_when_asked(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    assert robogrammar_render.backend() == "osmesa"
    monkeypatch.setenv("MUJOCO_GL", "egl")
    assert robogrammar_render.backend() == "egl"
    monkeypatch.setenv("PYOPENGL_PLATFORM", "glx")
    with pytest.raises(RuntimeError, match="PYOPENGL_PLATFORM is 'glx'; rendering offscreen needs"):
        robogrammar_render.backend()
    # PyOpenGL binds one platform per process: EGL is tried in a process of its own
    script = (
        "import numpy as np, coopt\n"
        "from coopt.envs.registry import make_problem\n"
        "design = make_problem('robogrammar', {}).sample_design(np.random.default_rng(0))\n"
        "env = coopt.make_env('robogrammar', design, length=4, render_mode='rgb_array')\n"
        "env.reset(); frame = env.render(); env.close()\n"
        "print(frame.shape, len(np.unique(frame.reshape(-1, 3), axis=0)) > 8)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | {"MUJOCO_GL": "egl"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=environment, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "(320, 480, 3) True"
