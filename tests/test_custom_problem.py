"""The template (examples/custom_problem): a real plug-in problem, run end to end through `coopt run`
from its folder (module:Class), and installed as a package whose entry point a worker resolves."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from coopt.envs.base import InvalidDesign
from coopt.envs.contract import check_problem

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "examples" / "custom_problem"
COOPT = Path(sys.executable).with_name("coopt")


def environment(*paths: Path) -> dict[str, str]:
    """This process's environment with coopt's code (and ``paths``) first on PYTHONPATH."""
    inherited = os.environ.get("PYTHONPATH", "")
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), *map(str, paths), inherited]),
        "RAY_AUTH_MODE": "disabled",
        "MPLBACKEND": "Agg",
    }


@pytest.fixture(scope="module")
def walker():
    sys.path.insert(0, str(TEMPLATE))
    try:
        from planar_walker import PlanarWalker

        yield PlanarWalker()
    finally:
        sys.path.remove(str(TEMPLATE))


def test_the_template_keeps_the_contract_and_its_episodes_are_deterministic(walker):
    check_problem(walker, "planar_walker:PlanarWalker")
    design = walker.sample_design(np.random.default_rng(3))
    params = np.random.default_rng(4).random(walker.n_params(design))
    first, again = walker.episode(design, params, 120, 0), walker.episode(design, params, 120, 9)
    assert first == again and first.steps == first.physics_steps == 120 and not first.failed
    assert walker.complexity(design).value == 2 * len(design["legs"])
    with pytest.raises(InvalidDesign, match=r"legs.0.thigh: must be a number in \[0.15, 0.5\]"):
        walker.validate({**design, "legs": [{**design["legs"][0], "thigh": 2.0}]})


def test_coopt_run_from_the_template_folder_runs_it_end_to_end(tmp_path):
    spec = yaml.safe_load((TEMPLATE / "walker.yaml").read_text())
    spec.update(
        name="tiny-walker",
        total_steps=4_000,
        seeds=[1],
        problem_params={"quantity": 4, "length": 100},
        search_params={"population": 4},
    )
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(spec))
    done = subprocess.run(
        [str(COOPT), "run", str(tmp_path / "tiny.yaml"), "--out", str(tmp_path / "runs"), "--workers", "1", "--quiet"],
        cwd=TEMPLATE,
        env=environment(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    folder = tmp_path / "runs" / "tiny-walker"
    frame = pd.read_parquet(folder / "evaluations.parquet")
    assert set(frame.problem) == {"planar_walker:PlanarWalker"} and not frame.failed.any()
    assert set(frame.phase) == {"search", "retrain"} and (folder / "summary.md").exists()
    ledger = sqlite3.connect(folder / "state.sqlite")
    for run_id, rows in frame.groupby("run_id"):
        used = ledger.execute("SELECT SUM(used) FROM ledger WHERE run_id = ?", (run_id,)).fetchone()[0]
        assert used == rows.steps.sum() <= spec["total_steps"]


def test_the_installed_template_is_found_by_its_entry_point(tmp_path):
    source, target = tmp_path / "source", tmp_path / "site"
    shutil.copytree(TEMPLATE, source)  # pip builds in the source folder; keep the repository clean
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    # a fresh process, as a worker is: only the installed package makes `planar_walker` resolvable
    probe = textwrap.dedent(
        """
        import json, numpy as np
        from coopt.services.experiment.spec import validate
        from coopt.workers.actor import Trainer
        from coopt.workers.protocol import Task
        experiment = validate({"name": "ep", "problem": "planar_walker", "total_steps": 2000, "seeds": 1,
                               "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
                               "problem_params": {"quantity": 3, "length": 60}})
        trainer = Trainer("w")
        problem = trainer.problem("planar_walker", {})
        design = problem.sample_design(np.random.default_rng(0))
        run = experiment.runs[0]
        task = Task("t", run.run_id, "planar_walker", {}, experiment.learner, {}, "search", 0, design,
                    3, 60, run.search_allowance.steps, 1)
        result = list(trainer.train(task))[-1]
        print(json.dumps({"module": type(problem).__module__, "file": __import__(type(problem).__module__).__file__,
                          "learner": experiment.learner, "search": experiment.search, "steps": result.steps,
                          "failed": result.failed}))
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=tmp_path,
        env=environment(target),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    answer = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(answer["file"]).parent == target
    assert (answer["learner"], answer["search"], answer["steps"], answer["failed"]) == (
        "cmaes",
        "tournament_ga",
        180,
        False,
    )
