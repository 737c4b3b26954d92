"""``coopt render``: a logged design replayed with its logged controller scores its logged fitness bit
for bit (every learner, every problem), and ``coopt run`` then ``coopt render`` on a tiny gym-rem 2D
experiment writes GIFs and stills that open with the expected frames; bad input is exit 2, named,
a replay that scores otherwise writes nothing, and a failed simulation renders up to its failure."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from PIL import Image, ImageSequence

import coopt
from coopt.envs.gym_view import Advance
from coopt.envs.registry import make_problem
from coopt.envs.rem2d.gym_env import Rem2DEnv
from coopt.services.analysis.report import write_report
from coopt.services.analysis.statistics import best_designs
from coopt.services.experiment.spec import validate
from coopt.services.render import Rendering, play, replay, stills
from coopt.workers.learners import make_learner
from coopt.workers.learners.base import Policy
from tests.service_harness import TINY

SPEC = {**TINY, "name": "seen", "seeds": [1]}  # single_phase @ 1 and retrain_every_new_best @ 0.5, length 100


def experiment(problem: str, learner_params: dict | None = None, problem_params: dict | None = None):
    return validate(
        {
            "name": "replayed",
            "problem": problem,
            "total_steps": 10**8,
            "seeds": 1,
            "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
            "learner_params": learner_params or {},
            "problem_params": problem_params or {},
        }
    )


@pytest.mark.parametrize(
    "problem, learner_params, quantity, length, steps",
    [
        ("rem2d", {}, 3, 60, 60),
        ("rem3d", {}, 2, 240, 240),
        ("robogrammar", {"first_samples": 8, "horizon": 4}, 6, 6, 6),
        ("evogym", {}, 2, 16, None),
    ],
    ids=["rem2d-cmaes", "rem3d-de", "robogrammar-mppi", "evogym-ppo"],
)
def test_a_trained_controller_replays_to_its_fitness_bit_for_bit(problem, learner_params, quantity, length, steps):
    spec = experiment(problem, learner_params)
    instance = make_problem(problem, spec.problem_params)
    rng = np.random.default_rng(2)
    design = instance.sample_design(rng)
    while problem == "rem3d" and instance.n_params(design) == 0:
        design = instance.sample_design(rng)
    learner = make_learner(spec.learner, spec.learner_params)
    outcome = list(learner.train(instance, design, quantity, length, seed=5))[-1]
    row = pd.Series(
        {
            "run_id": "r",
            "strategy": "single_phase",
            "budget_per_design": 1.0,
            "design_id": 3,
            "phase": "search",
            "complexity": instance.complexity(design).value,
            "fitness": outcome.fitness,
            "learner": spec.learner,
            "design": json.dumps(design),
            "controller": json.dumps(outcome.controller),
            "length": length,
        }
    )
    rendering = replay(spec, row, fps=25, size=(120, 80))
    played = rendering.playback
    assert rendering.replayed_fitness == outcome.fitness and rendering.matches
    assert played.steps == (steps or played.steps) and played.failed == outcome.failed
    assert len(played.frames) == 1 + -(-played.steps // played.stride)  # the start, every stride, the end
    assert all(frame.shape == (80, 120, 3) and frame.dtype == np.uint8 for frame in played.frames)


def coopt_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopt.services.cli", *args], cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """``coopt run`` of a tiny gym-rem 2D spec (one seed, two configurations), in a folder of its own."""
    root = tmp_path_factory.mktemp("seen")
    (root / "seen.yaml").write_text(yaml.safe_dump(SPEC, sort_keys=False))
    done = coopt_cli("run", "seen.yaml", "--out", "runs", "--workers", "1", "--quiet", cwd=root)
    assert done.returncode == 0, done.stderr
    return root / "runs" / "seen"


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as image:
        return [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(image)]


def test_coopt_render_writes_each_configurations_best_as_a_gif_of_what_was_scored(folder):
    done = coopt_cli("render", str(folder), cwd=folder)
    assert done.returncode == 0, done.stderr
    log = coopt.load(folder)
    *lines, last = done.stdout.strip().splitlines()
    assert len(lines) == 2  # one per configuration
    assert last == f"stills of each configuration's best design -> {folder / 'renders' / 'best-designs.png'}"
    with Image.open(folder / "renders" / "best-designs.png") as sheet:
        assert sheet.size == (4 * 240, 2 * (160 + 22))  # a row per configuration: a caption, 4 stills at half size
    for line in lines:
        run_id, _, design_id = line.split(" (")[0].split()
        path = Path(line.rsplit(" -> ", 1)[1])
        rows = log[(log.run_id == run_id) & (log.design_id == int(design_id))]
        logged = float(rows.fitness.iloc[-1])  # the design's quality row: its retrain, where it has one
        assert f"replayed fitness {logged!r}, logged {logged!r}" in line
        assert path == folder / "renders" / f"{run_id}-design{design_id}.gif" and path.is_file()
        frames = gif_frames(path)
        # 100 steps of 1/50 s at 25 fps: a frame every 2 steps, and the first
        assert len(frames) == 51 and all(frame.shape == (320, 480, 3) for frame in frames)
        assert (frames[0] != frames[-1]).any(axis=2).mean() > 0.01  # the robot moved (and the clock ran)
    retrained = [line for line in lines if line.startswith("retrain_every_new_best")]
    assert "(retrain," in retrained[0]  # a two-phase configuration's best is its retrained design


def test_one_design_as_a_still_or_a_smaller_gif(folder, tmp_path):
    log = coopt.load(folder)
    first = log.iloc[0]
    still = tmp_path / "still.png"
    done = coopt_cli(
        "render",
        str(folder),
        "--run",
        first.run_id,
        "--design",
        str(first.design_id),
        "--out",
        str(still),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert f"{first.run_id} design {first.design_id} (search" in done.stdout
    with Image.open(still) as image:
        assert image.size == (480, 320) and image.format == "PNG"
    small = tmp_path / "small.gif"
    done = coopt_cli(
        "render",
        str(folder),
        "--run",
        first.run_id,
        "--out",
        str(small),
        "--size",
        "160x96",
        "--fps",
        "10",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    frames = gif_frames(small)
    assert len(frames) == 1 + 100 // 5 and frames[0].shape == (96, 160, 3)  # a frame every 5 steps at 10 fps
    assert coopt.render(folder, run=first.run_id, out=tmp_path / "api.gif") == [tmp_path / "api.gif"]
    assert not (tmp_path / "renders").exists()  # the sheet is for each configuration's best only


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--run", "nope"],
            "--run: no run 'nope' in the log; its runs: single_phase-1-s1, retrain_every_new_best-0.5-s1",
        ),
        (["--design", "999"], "--design: no design 999 in the log"),
        (["--out", "one.gif"], "--out: 2 designs to render (the best of each configuration)"),
        (["--out", "one.mp4", "--run", "single_phase-1-s1"], "--out: one.mp4 must end in .gif or .png"),
        (["--fps", "0"], "--fps: must be a positive number"),
        (["--size", "4x4"], "--size: must be WIDTHxHEIGHT, each 16 to 4096 pixels, got (4, 4)"),
        (["--size", "wide"], "--size: must be WIDTHxHEIGHT in pixels, e.g. 480x320"),
        (["--design", "0", "--phase", "later"], "--phase: must be search or retrain, got 'later'"),
        (["--phase", "search"], "--phase: names one row of a design, so it needs --design"),
        (
            ["--run", "single_phase-1-s1", "--design", "0", "--phase", "retrain"],
            "--phase: design 0 of single_phase-1-s1 has no retrain row",
        ),
    ],
)
def test_bad_input_is_exit_2_naming_it_and_writes_nothing(folder, tmp_path, args, message):
    done = coopt_cli("render", str(folder), *args, cwd=tmp_path)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert not (tmp_path / "one.gif").exists() and not (tmp_path / "one.mp4").exists()


def test_a_retrained_designs_search_row_and_a_log_not_written_yet_render_too(folder, tmp_path):
    log = coopt.load(folder)
    retrained = log[log.phase == "retrain"].iloc[0]
    searched = log[(log.run_id == retrained.run_id) & (log.design_id == retrained.design_id)].iloc[0]
    assert searched.phase == "search"
    copy = tmp_path / "seen"  # as a running experiment's folder is: its store, no Parquet log yet
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("renders", "*.lock", "evaluations.parquet"))
    for phase, row in (("search", searched), ("retrain", retrained), (None, retrained)):
        written = coopt.render(
            copy, run=row.run_id, design=int(row.design_id), phase=phase, out=tmp_path / f"{phase}.png"
        )
        assert written == [tmp_path / f"{phase}.png"]
    done = coopt_cli(
        "render", str(copy), "--run", row.run_id, "--design", str(row.design_id), "--phase", "search", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    logged = float(searched.fitness)
    assert f"replayed fitness {logged!r}, logged {logged!r}" in done.stdout
    assert f"{row.run_id} design {row.design_id} (search" in done.stdout


def test_coopt_report_designs_shows_each_configurations_best_and_one_runs_new_bests(folder, tmp_path):
    copy = tmp_path / "seen"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("renders", "figures", "*.lock"))
    done = coopt_cli("report", str(copy), "--resamples", "50", cwd=tmp_path)
    assert done.returncode == 0 and not (copy / "figures" / "designs.png").exists()  # only when asked for
    done = coopt_cli("report", str(copy), "--resamples", "50", "--designs", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with Image.open(copy / "figures" / "designs.png") as image:
        assert image.format == "PNG" and image.width > 1000
    assert "`figures/designs.png`: a still of each configuration's best design" in (copy / "summary.md").read_text()

    # the rows it shows: the best of each configuration, then a run's new bests (the best design's run unless named)
    log = coopt.load(folder)
    shown: list[list[tuple]] = []
    replayed = stills(copy)

    def recorded(rows):
        shown.append(list(zip(rows.run_id, rows.design_id, rows.phase)))
        return replayed(rows)

    best = best_designs(log)
    for run in (None, "retrain_every_new_best-0.5-s1"):
        shown.clear()
        write_report(copy, resamples=50, stills=recorded, designs_run=run)
        searched = log[(log.run_id == (run or best.loc[best.fitness.idxmax(), "run_id"])) & (log.phase == "search")]
        new_bests = searched[searched.is_new_best]
        assert len(new_bests) <= 6  # all of them, then (more are thinned evenly to 6)
        assert shown == [
            list(zip(best.run_id, best.design_id, best.phase)),
            [(r.run_id, r.design_id, "search") for r in new_bests.itertuples()],
        ]
        assert len(shown[1]) >= 1 and shown[0][1][2] == "retrain"  # a two-phase configuration's best: its retrain

    for args, message in [
        (["--designs", "--designs-run", "nope"], "designs_run: no run 'nope' in the log; its runs: single_phase-1-s1"),
        (["--designs-run", "single_phase-1-s1"], "designs_run: names the run of the designs figure, so it needs"),
        (["--designs", "--as-study"], "designs: the designs figure is coopt's, not the study's"),
    ]:
        done = coopt_cli("report", str(copy), *args, cwd=tmp_path)
        assert done.returncode == 2 and message in done.stderr, done.stderr


def test_a_folder_without_an_experiment_is_named(tmp_path):
    done = coopt_cli("render", str(tmp_path), cwd=tmp_path)
    assert done.returncode == 2 and f"{tmp_path}: no experiment here (no state.sqlite with a spec)" in done.stderr


def test_a_replay_that_does_not_score_the_log_writes_nothing_and_shows_both_numbers(folder, tmp_path):
    copy = tmp_path / "seen"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("renders", "*.lock"))
    log = pd.read_parquet(copy / "evaluations.parquet")
    row = log.index[0]
    true = float(log.loc[row, "fitness"])
    log.loc[row, "fitness"] = true + 1e-9  # the log now claims what the simulation never scored
    log.to_parquet(copy / "evaluations.parquet")
    run_id, design_id = log.loc[row, "run_id"], log.loc[row, "design_id"]
    done = coopt_cli("render", str(copy), "--run", run_id, "--design", str(design_id), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "the replay does not score what was logged, so nothing was written" in done.stderr
    assert f"replayed fitness {true!r}, logged {true + 1e-9!r}" in done.stderr
    assert not (copy / "renders").exists()


class BlowsUp(Rem2DEnv):
    """A gym-rem 2D view whose simulation goes unstable at its 5th step."""

    def _advance(self, action, t):
        advance = super()._advance(action, t)
        return advance if t < 4 else Advance(advance.observation, advance.fitness, unstable="runaway: module 0 (test)")


def test_a_failed_simulation_renders_up_to_the_failure_and_says_so():
    problem = make_problem("rem2d", {})
    design = problem.sample_design(np.random.default_rng(0))
    env = BlowsUp(problem, design, 50, render_mode="rgb_array")
    played = play(env, Policy(lambda observation, step: np.zeros(env.action_space.shape), 50), fps=25)
    assert (played.steps, played.failed, played.reason) == (5, True, "runaway: module 0 (test)")
    assert played.fitness == problem.failure_fitness and len(played.frames) == 1 + 2 + 1  # steps 0, 2, 4 and 5
    rendering = Rendering("r", 1, "single_phase @ 1", "search", 3, problem.failure_fitness, played)
    assert rendering.matches
    assert rendering.describe().endswith("; the simulation failed at step 5: runaway: module 0 (test)")
