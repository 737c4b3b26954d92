"""The set-up builds evogym once and reuses it: the wheel is cached, the venv imports it.

``make test`` runs scripts/build_evogym.py before the tests, so by now it has
built (or reused) the wheel; running it again must be a quick no-op.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "build_evogym.py"


def build_script():
    spec = importlib.util.spec_from_file_location("build_evogym", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_wheel_is_cached_and_installed():
    build = build_script()
    wheel = build.cached_wheel()
    assert wheel is not None and wheel.parent == ROOT / ".cache" / "wheels"
    assert build.installed_version() == build.VERSION == "2.0.0+coopt.1"


def test_running_the_set_up_again_reuses_the_install():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert "already installed" in done.stdout and "import evogym.envs works" in done.stdout


def test_evogym_envs_import_in_the_venv_without_a_display():
    code = (
        "import gymnasium, evogym.envs; spec = gymnasium.spec('Walker-v0');"
        "print(spec.max_episode_steps, evogym.envs.BenchmarkBase.DATA_PATH)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    steps, data_path = done.stdout.split()[-2:]
    assert steps == "500" and (Path(data_path) / "Walker-v0.json").exists()


def test_a_patch_that_no_longer_matches_fails_naming_the_file(tmp_path):
    build = build_script()
    target = tmp_path / "base.py"
    target.write_text("import os\n")
    with pytest.raises(build.BuildError, match=r"patching base.py: expected 'import pkg_resources\\n' exactly once"):
        build.replace(target, "import pkg_resources\n", "")
