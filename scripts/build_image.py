"""Build docker/Dockerfile with podman on a host that reaches no container registry.

Why this exists: the project's machines reach Debian's mirror and PyPI (through
the host's pip settings: /etc/pip.conf, its CA bundle, local wheel folders) but
no container registry, so ``python:3.11-slim-bookworm`` cannot be pulled, and
not PyTorch's CPU index, whose torch 2.13.0 lies on the host's disk. A build
there takes three steps:

1. the base: ``scripts/build-python-base.sh``, a stand-in for the official
   image made from Debian's packages (how it differs: that script's header);
2. the wheelhouse: every wheel the Dockerfile's pip installs, fetched by the
   host's pip into ``.cache/image-wheels/`` (git-ignored) - CPU torch from the
   host's disk, requirements.lock, the build back-ends of coopt and evogym, and
   evogym's source archive (the image builds it, as on a cluster), with a
   ``pip.conf`` that makes pip use only that folder;
3. ``podman build`` of the unchanged Dockerfile, the wheelhouse mounted at
   ``/wheelhouse`` and ``PIP_CONFIG_FILE`` pointing at its ``pip.conf``.

podman runs with docker/containers.conf (``scripts/podman.sh``). Layers are
cached: a second build with nothing changed takes seconds. Prints what the
build cost (minutes, image size) at the end; exits non-zero on any failure.

Usage: ``.venv/bin/python scripts/build_image.py [--tag coopt:latest]`` (as root).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parent
ROOT = SCRIPTS.parent
sys.path.insert(0, str(SCRIPTS))
import build_evogym  # noqa: E402  (its pins: evogym's source archive and build back-end)

BASE = "localhost/coopt-python:3.11-bookworm"
WHEELS = ROOT / ".cache" / "image-wheels"
PODMAN = [str(SCRIPTS / "podman.sh")]
# The Dockerfile's pins beside requirements.lock (its pip, its torch) and coopt's build back-end
# (pyproject.toml: setuptools>=68, with cffi from the lock).
WHEELS_PINNED = ["pip==25.3", "torch==2.13.0", "setuptools==84.2.1"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tag", default="coopt:latest", help="the image's name (docker/compose.yaml uses coopt:latest)"
    )
    tag = parser.parse_args().tag
    started = time.monotonic()
    try:
        run(["bash", str(SCRIPTS / "build-python-base.sh"), BASE], what="the base image")
        fill_wheelhouse()
        run(
            [
                *PODMAN,
                "build",
                "--volume",
                f"{WHEELS}:/wheelhouse:ro",
                "--build-arg",
                f"PYTHON_IMAGE={BASE}",
                "--build-arg",
                "PIP_CONFIG_FILE=/wheelhouse/pip.conf",
                "--file",
                str(ROOT / "docker" / "Dockerfile"),
                "--tag",
                tag,
                str(ROOT),
            ],
            what="podman build",
        )
    except subprocess.CalledProcessError as err:
        print(f"build_image: FAILED: {err.cmd[0]} exited {err.returncode} (its output is above)", file=sys.stderr)
        return 1
    minutes = (time.monotonic() - started) / 60
    print(f"build_image: {tag} in {minutes:.1f} min; {image_size_mb(tag):,.0f} MB")
    return 0


def fill_wheelhouse() -> None:
    """The host's pip fetches what the image's pip will install; files already there are kept."""
    WHEELS.mkdir(parents=True, exist_ok=True)
    pip = [sys.executable, "-m", "pip", "--quiet", "download", "--no-deps", "--dest", str(WHEELS)]
    packages = [*WHEELS_PINNED, *build_evogym.BUILD_REQUIRES]
    run([*pip, *packages, "--requirement", str(ROOT / "requirements.lock")], what="the wheelhouse")
    evogym = f"evogym=={build_evogym.UPSTREAM_VERSION}"
    run([*pip, "--no-binary", "evogym", "--ignore-requires-python", evogym], what="evogym's source")
    (WHEELS / "pip.conf").write_text("[global]\nno-index = true\nfind-links = /wheelhouse\n")


def image_size_mb(tag: str) -> float:
    done = subprocess.run([*PODMAN, "image", "inspect", tag], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)[0]["Size"] / 1e6


def run(command: list[str], what: str) -> None:
    print(f"build_image: {what}", flush=True)
    subprocess.run(command, check=True)


if __name__ == "__main__":
    sys.exit(main())
