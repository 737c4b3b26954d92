"""Build and install evogym 2.0.0 for this venv's Python, once per machine.

Why this exists: evogym 2.0.0 on PyPI has only a cp310 Linux wheel and
declares Python < 3.11. Its source archive builds on 3.11 after four fixes,
applied here to the verified archive:

- its bundled pybind11 2.9 does not compile against Python 3.11 ("invalid use
  of incomplete type PyFrameObject"): CMake uses pybind11 2.13.6 from the
  build environment instead, and the bundled copy is deleted;
- ``evogym/envs/base.py`` imports ``pkg_resources`` (gone from setuptools >= 81)
  only to find its ``sim_files`` folder: it is found next to the module instead,
  which works with any setuptools, so nothing has to be pinned in the venv;
- the metadata's ``requires-python <3.11`` and ``numpy<2`` are dropped (the
  Python code runs on numpy 2; pybind11 2.13 supports it);
- the version gets the local label ``+coopt.N``, so a cached wheel built from
  an older set of fixes is never reused (bump ``PATCH_LEVEL`` when they change).

The wheel is kept in ``.cache/wheels/`` (git-ignored): later set-ups install it
without building. Missing apt build dependencies are installed first (as
root). Any failure prints what went wrong and exits non-zero.

Usage: ``.venv/bin/python scripts/build_evogym.py`` (the Makefile runs it).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

UPSTREAM_VERSION = "2.0.0"
PATCH_LEVEL = 1
VERSION = f"{UPSTREAM_VERSION}+coopt.{PATCH_LEVEL}"
SDIST_SHA256 = "03960296a24548a0c662e06aa4c98b8b5b47b997a004e3a53fa0f7fd03541e70"
BUILD_REQUIRES = ["setuptools==84.2.1", "wheel==0.48.0", "pybind11==2.13.6"]

# Debian packages the C++ simulator needs to build (GLFW and GLEW are compiled
# in, so only their system headers are needed).
APT_PACKAGES = [
    "cmake",
    "g++",
    "make",
    "libgl1-mesa-dev",
    "libglu1-mesa-dev",
    "libx11-dev",
    "libxrandr-dev",
    "libxinerama-dev",
    "libxcursor-dev",
    "libxi-dev",
]

ROOT = Path(__file__).resolve().parent.parent
WHEELS = ROOT / ".cache" / "wheels"


class BuildError(RuntimeError):
    """A step that failed; the message says which and what to do about it."""


def main() -> int:
    try:
        if installed_version() == VERSION:
            print(f"build_evogym: evogym {VERSION} already installed")
        else:
            wheel = cached_wheel() or build_wheel()
            pip("install", "--no-deps", "--force-reinstall", str(wheel))
        check_import()
    except BuildError as err:
        print(f"build_evogym: FAILED: {err}", file=sys.stderr)
        return 1
    return 0


def installed_version() -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("evogym")
    except PackageNotFoundError:
        return None


def python_tag() -> str:
    return f"cp{sys.version_info.major}{sys.version_info.minor}"


def cached_wheel() -> Path | None:
    matches = sorted(WHEELS.glob(f"evogym-{VERSION}-{python_tag()}-{python_tag()}-*.whl"))
    if matches:
        print(f"build_evogym: reusing cached wheel {matches[0].relative_to(ROOT)}")
        return matches[0]
    return None


def build_wheel() -> Path:
    ensure_apt_packages()
    WHEELS.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="evogym-build-") as tmp:
        work = Path(tmp)
        sdist = download_sdist(work)
        source = unpack(sdist, work)
        patch_source(source)
        print(f"build_evogym: building evogym {VERSION} (about a minute on 2 cores)")
        pip("wheel", "--no-deps", "--wheel-dir", str(work / "dist"), str(source))
        built = sorted((work / "dist").glob("evogym-*.whl"))
        if len(built) != 1:
            raise BuildError(f"pip wheel produced {[p.name for p in built]}, expected one evogym wheel")
        target = WHEELS / built[0].name
        shutil.move(built[0], target)  # moved in only when complete, so a cached wheel is never partial
    print(f"build_evogym: cached {target.relative_to(ROOT)}")
    return target


def ensure_apt_packages() -> None:
    missing = [p for p in APT_PACKAGES if not dpkg_installed(p)]
    if not missing:
        return
    if shutil.which("apt-get") is None or os.geteuid() != 0:
        raise BuildError(
            "the evogym build needs these Debian packages: " + " ".join(missing) + " "
            "(install them as root with apt-get, then rerun)"
        )
    print(f"build_evogym: installing build dependencies: {' '.join(missing)}")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    run(["apt-get", "update"], env=env, what="apt-get update")
    run(["apt-get", "install", "-y", "--no-install-recommends", *missing], env=env, what="apt-get install")


def dpkg_installed(package: str) -> bool:
    if shutil.which("dpkg-query") is None:
        return False
    done = subprocess.run(["dpkg-query", "-W", "-f=${Status}", package], capture_output=True, text=True, check=False)
    return done.returncode == 0 and done.stdout.strip() == "install ok installed"


def download_sdist(work: Path) -> Path:
    # evogym declares Python < 3.11, so pip must be told to fetch it anyway. Only evogym's
    # source: its build back-end (setuptools, wheel) comes as wheels, so a wheels-only
    # folder serves it too (scripts/build_image.py's).
    pip(
        "download",
        "--no-deps",
        "--no-binary",
        "evogym",
        "--ignore-requires-python",
        "--dest",
        str(work),
        f"evogym=={UPSTREAM_VERSION}",
    )
    sdist = work / f"evogym-{UPSTREAM_VERSION}.tar.gz"
    if not sdist.exists():
        raise BuildError(f"pip download did not produce {sdist.name}")
    digest = hashlib.sha256(sdist.read_bytes()).hexdigest()
    if digest != SDIST_SHA256:
        raise BuildError(f"{sdist.name} has sha256 {digest}, expected {SDIST_SHA256}")
    return sdist


def unpack(sdist: Path, work: Path) -> Path:
    # The archive's digest is checked first; tarfile's "data" filter guards the paths too where
    # Python has it (3.11.4 and later: not Debian's 3.11.2, which the stand-in base image has).
    safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
    with tarfile.open(sdist) as archive:
        archive.extractall(work, **safe)
    return work / f"evogym-{UPSTREAM_VERSION}"


def patch_source(source: Path) -> None:
    """Apply the fixes listed in the module docstring; each must match exactly once."""
    requires = ", ".join(f'"{r}"' for r in BUILD_REQUIRES)
    replace(source / "pyproject.toml", 'requires = ["setuptools", "wheel"]', f"requires = [{requires}]")
    replace(source / "pyproject.toml", 'version = "2.0.0"', f'version = "{VERSION}"')
    replace(source / "pyproject.toml", 'requires-python = ">=3.7, <3.11"', 'requires-python = ">=3.7"')
    replace(source / "pyproject.toml", '"numpy<2.0.0",', '"numpy",')
    replace(
        source / "setup.py",
        "cmake_args = ['-DCMAKE_LIBRARY_OUTPUT_DIRECTORY=' + extdir,",
        "import pybind11\n"
        "        cmake_args = ['-DCMAKE_LIBRARY_OUTPUT_DIRECTORY=' + extdir,\n"
        "                      '-Dpybind11_DIR=' + pybind11.get_cmake_dir(),",
    )
    simulator = source / "evogym" / "simulator"
    # find_package at the top level: imported targets are visible only below the
    # folder that found them, and SimulatorCPP/ is a sibling of externals/.
    replace(
        simulator / "CMakeLists.txt",
        "set(EXTERNAL_ROOT ${PROJECT_SOURCE_DIR}/externals)",
        "find_package(pybind11 2.10 CONFIG REQUIRED)\n\nset(EXTERNAL_ROOT ${PROJECT_SOURCE_DIR}/externals)",
    )
    replace(simulator / "externals" / "CMakeLists.txt", "add_subdirectory(pybind11)", "")
    shutil.rmtree(simulator / "externals" / "pybind11")
    base = source / "evogym" / "envs" / "base.py"
    replace(base, "import pkg_resources\n", "")
    replace(
        base,
        "DATA_PATH = pkg_resources.resource_filename('evogym.envs', os.path.join('sim_files'))",
        "DATA_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'sim_files')",
    )


def replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    if text.count(old) != 1:
        raise BuildError(f"patching {path.name}: expected {old!r} exactly once, found it {text.count(old)} times")
    path.write_text(text.replace(old, new))


def check_import() -> None:
    done = subprocess.run(
        [sys.executable, "-c", "import evogym.envs, gymnasium; gymnasium.spec('Walker-v0')"],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise BuildError(
            "evogym is installed but `import evogym.envs` fails (is requirements.lock, with gymnasium, "
            f"installed?):\n{done.stderr.strip()}"
        )
    print(f"build_evogym: import evogym.envs works (evogym {installed_version()})")


def pip(*args: str) -> None:
    run([sys.executable, "-m", "pip", "--quiet", *args], what=f"pip {args[0]}")


def run(command: list[str], what: str, env: dict[str, str] | None = None) -> None:
    if subprocess.run(command, env=env, check=False).returncode != 0:
        raise BuildError(f"{what} failed (its output is above): {' '.join(command)}")


if __name__ == "__main__":
    sys.exit(main())
