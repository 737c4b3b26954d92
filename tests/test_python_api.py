"""`import coopt`: run a spec given as a mapping, a path or the pydantic model, load its log, redraw
its report, and replay a logged design and controller in the design's Gymnasium env."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml

import coopt
from coopt.envs.base import Design
from coopt.envs.registry import make_problem
from coopt.envs.rem2d import design as rem2d_design
from coopt.envs.rem2d.controller import joint_targets, waves
from coopt.envs.rem2d.gym_env import Rem2DEnv
from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.services.experiment import runner
from tests.service_harness import TINY

SPEC = {**TINY, "name": "api", "seeds": [1]}


@pytest.fixture(scope="module")
def folder(ray_session, tmp_path_factory):
    return coopt.run(SPEC, out=tmp_path_factory.mktemp("api"), workers=1, progress=False)


def test_run_returns_the_folder_and_load_reads_its_log(folder):
    assert folder.name == "api" and (folder / "evaluations.parquet").exists()
    frame = coopt.load(folder)
    assert set(frame.run_id) == {"single_phase-1-s1", "retrain_every_new_best-0.5-s1"}
    assert list(coopt.load(folder, columns=["fitness"]).columns) == ["fitness"]


def test_a_yaml_path_and_the_model_are_the_same_spec_and_resume_the_same_folder(folder, tmp_path):
    path = tmp_path / "api.yaml"
    path.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    before = coopt.load(folder)
    assert coopt.run(path, out=folder.parent, workers=1, progress=False) == folder
    assert coopt.run(coopt.ExperimentSpec.model_validate(SPEC), out=folder.parent, workers=1, progress=False) == folder
    assert coopt.load(folder).fitness.tolist() == before.fitness.tolist()  # resumed: nothing ran again


def test_a_finished_spec_run_again_starts_no_ray(folder, monkeypatch):
    """Nothing is left to dispatch, so no worker pool - the only thing that starts Ray - is made."""

    def no_pool(*args, **kwargs):
        raise AssertionError("a worker pool (and so a Ray) was started for a finished experiment")

    monkeypatch.setattr(runner, "WorkerPool", no_pool)
    before = coopt.load(folder)
    assert coopt.run(SPEC, out=folder.parent, workers=1, progress=False) == folder
    pd.testing.assert_frame_equal(coopt.load(folder), before)


def test_bad_input_names_the_field(tmp_path):
    with pytest.raises(coopt.SpecError, match="^total_steps"):
        coopt.run({**SPEC, "total_steps": -1}, out=tmp_path)
    with pytest.raises(coopt.SpecError, match="^spec: cannot read"):
        coopt.run(str(tmp_path / "missing.yaml"), out=tmp_path)
    with pytest.raises(coopt.SpecError, match="^workers"):
        coopt.run(SPEC, out=tmp_path, workers=0)
    assert not any(tmp_path.iterdir())


def test_report_redraws_the_figures(folder):
    written = coopt.report(folder, confidence=0.9, resamples=200, formats=["svg"])
    assert {p.name for p in written} >= {"best_so_far.svg", "summary.md", "summary.csv"}


def test_the_best_logged_design_replays_to_its_fitness_in_its_gym_env(folder):
    best = coopt.load(folder).query("phase == 'search'").sort_values("fitness").iloc[-1]
    design, params = json.loads(best.design), np.asarray(json.loads(best.controller)["params"])
    problem = make_problem("rem2d", {})
    modules = [visit.module for visit in rem2d_design.iter_modules(design)]
    targets = joint_targets(waves(params, modules, problem.build_world(design).joint_modules), int(best.length))
    env = coopt.make_env(best.problem, design, length=int(best.length))
    env.reset(seed=0)
    for row in targets:
        _, _, terminated, truncated, info = env.step(row)
        if terminated or truncated:
            break
    assert info["fitness"] == best.fitness


class ShortRem2D(Rem2DProblem):
    """A plug-in whose ``make_env`` needs its length (no default of its own), with a default_length of 50."""

    default_length = 50

    def make_env(self, design: Design, length: int) -> Rem2DEnv:
        assert isinstance(length, int), f"make_env got length={length!r}"
        return Rem2DEnv(self, design, length)


def test_make_env_without_length_gives_the_plugin_its_default_length():
    design = make_problem("rem2d", {}).sample_design(np.random.default_rng(0))
    assert coopt.make_env(f"{__name__}:ShortRem2D", design).length == 50
    assert coopt.make_env(f"{__name__}:ShortRem2D", design, length=7).length == 7
