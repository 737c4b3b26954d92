"""gym-rem 3D's tasks (``problem_params.task``): the arenas are pybullet heightfields as gym-rem loads
them (heights at hand-checked points, the extent, the position), the robot spawns as on the flat
task, an episode runs on each, the flat task is the study's bit for bit, and a missing heightmap is
refused at the door naming the field.

The heightmaps are the study's files, not shipped (envs/rem3d/arena.py): the arena tests need
``scripts/fetch_gym_rem_heightmaps.py`` run once, and say so when they are skipped."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pybullet as pb
import pytest
from PIL import Image

from coopt.envs.rem3d.arena import ARENAS, HEIGHTMAPS_VARIABLE, STUDY_TASK, TASKS, heightmap_path, load_arena
from coopt.envs.rem3d.arena import surface as arena_surface
from coopt.envs.rem3d.problem import Rem3DProblem
from coopt.services.experiment.spec import validate
from tests.in_process import in_process_rows

HERE = all(heightmap_path(task).is_file() for task in ARENAS)
needs_heightmaps = pytest.mark.skipif(not HERE, reason="run scripts/fetch_gym_rem_heightmaps.py first")

# Hand-checked from the PNGs (red channel at the centre, row 256 column 255; the lowest and highest
# value) and gym-rem's scale and position: z = (v / 255 - (lo + hi) / 2 / 255) x sz + position z.
CENTRE = {
    "ModularColosseum3D-v0": (0 / 255 - (0 + 255) / 2 / 255) * 0.1,  # the arena's floor: -0.05
    "ModularDitch3D-v0": (183 / 255 - (0 + 183) / 2 / 255) * 0.1 - 0.035,  # the plateau: +0.0009
    "ModularSquareDitch3D-v0": (153 / 255 - (0 + 153) / 2 / 255) * 0.18 - 0.045,  # +0.009
}


def surface(client: int, x: float, y: float) -> float:
    hit = pb.rayTest([x, y, 5.0], [x, y, -5.0], physicsClientId=client)[0]
    assert hit[0] >= 0, f"no ground at ({x}, {y})"
    return hit[3][2]


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(physicsClientId=cid)


def design_with_servos(problem: Rem3DProblem):
    rng = np.random.default_rng(1)
    while problem.n_params(design := problem.sample_design(rng)) == 0:
        pass
    return design


@needs_heightmaps
@pytest.mark.parametrize("task", CENTRE)
def test_the_height_under_the_spawn_is_the_hand_checked_one(client, task):
    load_arena(client, task)
    assert surface(client, 0.0075, 0.0075) == pytest.approx(CENTRE[task], abs=1e-6)


@needs_heightmaps
@pytest.mark.parametrize("task", ARENAS)
def test_the_heightfield_is_the_png_at_gym_rems_scale_and_position(client, task):
    """512 x 512 pixels at 0.015 m: 7.665 m across, centred; every grid point's height is its pixel's."""
    terrain = load_arena(client, task)
    arena = ARENAS[task]
    low, high = pb.getAABB(terrain, physicsClientId=client)
    assert low[0] == pytest.approx(-511 / 2 * 0.015) and high[1] == pytest.approx(511 / 2 * 0.015)
    red = np.asarray(Image.open(heightmap_path(task)))[..., 0].astype(float) / 255
    assert red.shape == (512, 512)
    middle = (red.min() + red.max()) / 2
    grid_x, grid_y, grid_z = arena_surface(task)
    for i, j in ((100, 200), (256, 256), (400, 30), (17, 490), (300, 311)):
        x, y = (i - 511 / 2) * arena.scale[0], (j - 511 / 2) * arena.scale[1]
        expected = (red[j, 511 - i] - middle) * arena.scale[2] + arena.position[2]
        assert surface(client, x, y) == pytest.approx(expected, abs=1e-6)
        assert (grid_x[i], grid_y[j], grid_z[j, i]) == pytest.approx((x, y, expected), abs=1e-9)  # what render draws


@needs_heightmaps
@pytest.mark.parametrize("task", ARENAS)
def test_the_robot_spawns_as_on_the_flat_task_and_an_episode_runs(task):
    """The same genome builds the same body at the same place (pruned against the plane, as gym-rem
    does before it loads the terrain); the terrain replaces the plane; the episode's fitness differs."""
    flat, arena = Rem3DProblem(), Rem3DProblem(task=task)
    design = design_with_servos(flat)
    robots = [problem.build_robot(design) for problem in (flat, arena)]
    placed = [
        [
            pb.getLinkState(r.body, j, physicsClientId=r.client)[0]
            for j in range(pb.getNumJoints(r.body, physicsClientId=r.client))
        ]
        + [pb.getBasePositionAndOrientation(r.body, physicsClientId=r.client)[0]]
        for r in robots
    ]
    assert placed[0] == placed[1]
    assert [pb.getNumBodies(physicsClientId=r.client) for r in robots] == [2, 2]  # robot and plane / terrain
    params = np.random.default_rng(0).uniform(0, 1, flat.n_params(design))
    on_flat, on_arena = flat.episode(design, params, 240, 0), arena.episode(design, params, 240, 0)
    assert not on_arena.failed and on_arena.steps == 240 and np.isfinite(on_arena.fitness)
    assert on_arena.fitness != on_flat.fitness
    assert arena.episode(design, params, 240, 0) == on_arena  # deterministic


def test_the_flat_task_named_is_the_study_default_bit_for_bit():
    plain, named = Rem3DProblem(), Rem3DProblem(task=STUDY_TASK)
    design = design_with_servos(plain)
    params = np.random.default_rng(0).uniform(0, 1, plain.n_params(design))
    assert plain.episode(design, params, 480, 0) == named.episode(design, params, 480, 0)
    assert TASKS[0] == STUDY_TASK == "ModularLocomotion3D-v0" and set(TASKS[1:]) == set(ARENAS)


SPEC = {
    "name": "rem3d-task",
    "problem": "rem3d",
    "total_steps": 700_000,
    "seeds": 1,
    "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
}


TINY = {
    **SPEC,
    "total_steps": 1_200,
    "problem_params": {"quantity": 2, "length": 100},
    "search_params": {"population": 4},
}


def test_the_flat_task_named_writes_the_rows_of_a_spec_without_it(tmp_path):
    plain = in_process_rows(TINY, tmp_path / "plain")
    named = in_process_rows(
        {**TINY, "problem_params": {**TINY["problem_params"], "task": STUDY_TASK}}, tmp_path / "named"
    )
    pd.testing.assert_frame_equal(plain, named)
    assert len(plain) >= 4


@needs_heightmaps
def test_an_arena_runs_end_to_end(tmp_path):
    rows = in_process_rows(
        {**TINY, "problem_params": {**TINY["problem_params"], "task": "ModularRipple3D-v0"}}, tmp_path / "ripple"
    )
    assert len(rows) >= 4 and not rows["failed"].any() and np.isfinite(rows["fitness"]).all()


def test_an_unknown_task_or_a_missing_heightmap_is_refused_naming_the_field(monkeypatch, tmp_path):
    with pytest.raises(ValueError, match=r"problem_params\.task: unknown task 'ModularLocomotion2D-v0'; known: "):
        validate({**SPEC, "problem_params": {"task": "ModularLocomotion2D-v0"}})
    monkeypatch.setenv(HEIGHTMAPS_VARIABLE, str(tmp_path))
    with pytest.raises(
        ValueError, match=r"problem_params\.task: ModularRipple3D-v0 needs gym-rem's heightmap .*custom3"
    ):
        validate({**SPEC, "problem_params": {"task": "ModularRipple3D-v0"}})
    validate({**SPEC, "problem_params": {"task": STUDY_TASK}})  # the flat task needs no file


def test_a_heightmap_becomes_the_heightfield_the_loader_documents(client, tmp_path, monkeypatch):
    """Runs without the study's files: a made-up PNG (not square, random heights) in the heightmaps folder
    loads as arena.py says pybullet maps pixels to heights, at the arena's scale and position."""
    task = "ModularDitch3D-v0"  # an arena with a position
    arena, (w, h) = ARENAS[task], (40, 24)
    red = np.random.default_rng(5).integers(10, 240, size=(h, w)).astype(np.uint8)
    monkeypatch.setenv(HEIGHTMAPS_VARIABLE, str(tmp_path))
    Image.fromarray(np.stack([red, red, red], axis=-1)).save(tmp_path / arena.heightmap)
    load_arena(client, task)
    values = red.astype(float) / 255
    middle = (values.min() + values.max()) / 2
    for i, j in ((3, 4), (20, 12), (38, 1), (9, 22), (25, 17)):
        x, y = (i - (w - 1) / 2) * arena.scale[0], (j - (h - 1) / 2) * arena.scale[1]
        expected = (values[j, w - 1 - i] - middle) * arena.scale[2] + arena.position[2]
        assert surface(client, x, y) == pytest.approx(expected, abs=1e-6)
