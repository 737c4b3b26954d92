"""The wheel installs one import package, ``coopt``, and runs a spec outside the checkout.

The wheel is built from this checkout (rem2d's loop compiled into it), then
installed with ``--no-deps`` into a fresh virtual environment that borrows the
project venv's third-party packages through a ``.pth`` line (a directory named
in a ``.pth`` file is put on the path, its own ``.pth`` files - the editable
install's finder among them - are not run). ``coopt run`` then runs there, in a
folder outside the checkout, so nothing of the checkout can be imported.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from tests.service_harness import ROOT, spec

SPEC = spec(
    "wheel",
    seeds=[1],
    strategies=[{"name": "single_phase", "budget_per_design": 1.0}],
    total_steps=2_000,
    problem_params={"quantity": 4, "length": 100, "engine": "pymunk"},
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel of the checkout's tracked files, built in a copy: a checkout's own build/ folder
    may hold files of an earlier layout, which setuptools would put in the wheel."""
    source, out = tmp_path_factory.mktemp("source"), tmp_path_factory.mktemp("wheel")
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True, text=True)
    for name in filter(None, tracked.stdout.split("\0")):
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    pip = [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(out)]
    subprocess.run([*pip, str(source)], check=True, capture_output=True)
    (built,) = out.glob("coopt-*.whl")
    return built


def test_the_wheel_holds_one_top_level_package_coopt_with_its_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {
        "coopt",
        f"{wheel.name.split('-')[0]}-{wheel.name.split('-')[1]}.dist-info",
    }
    packaged = {n.rsplit("/", 1)[0] for n in names if n.endswith("/__init__.py")}
    for folder in ("services", "workers", "envs", "strategies"):
        for init in (ROOT / folder).rglob("__init__.py"):
            assert "coopt/" + str(init.parent.relative_to(ROOT)) in packaged, init
    assert any(n.startswith("coopt/envs/rem2d/_drive") and n.endswith(".so") for n in names)
    assert "coopt/services/server/static/index.html" in names
    assert "coopt/envs/robogrammar/grammar_apr30.dot" in names


def test_the_installed_wheel_runs_a_spec_outside_the_checkout(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    borrowed = [p for p in sys.path if p.endswith("site-packages")]  # this venv's third-party packages
    (site / "borrowed.pth").write_text("\n".join(borrowed) + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps", str(wheel)],
        check=True,
        capture_output=True,
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    (work / "spec.yaml").write_text(yaml.safe_dump(SPEC))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"RAY_AUTH_MODE": "disabled"}
    done = subprocess.run(
        [str(env_dir / "bin" / "coopt"), "run", "spec.yaml", "--out", "runs", "--quiet"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    where = subprocess.run(
        [
            str(python),
            "-c",
            "import coopt.envs.rem2d.native as n, coopt.services; print(n.__file__); print(coopt.services.__file__)",
        ],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(path.startswith(str(site)) for path in where), where
    assert pq.read_table(work / "runs" / "wheel" / "evaluations.parquet").num_rows > 0
