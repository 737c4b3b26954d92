"""docker/Dockerfile built and run for real, with podman (issue 26).

The image is built by ``scripts/build_image.py`` (a stand-in base from Debian's
packages, pip reading a folder of wheels the host fetched: the project's
machines reach no container registry). Then a tiny ``coopt run`` runs inside
it, and docker/compose.yaml's three roles run as containers on this host (a
Ray head, one worker, the coordinator; Ray's token authentication on, the API
on 127.0.0.1) and finish a spec submitted over REST, whose log is read back.

Not part of ``make test``: a build from nothing took about 25 minutes on 2
cores (evogym and rem2d's loop are compiled in the image), more than the whole
suite. ``make image-test`` runs it (the ``image`` marker, deselected by
pyproject.toml's addopts); a second run reuses podman's layers. Skipped, with
the reason, where podman or podman-compose is missing (the set-up installs
them: scripts/install-podman.sh) or the user is not root (the base image is
made with debootstrap).

podman runs no health checks by itself here (it schedules them with systemd
timers, and these machines run no systemd), so compose's ``depends_on:
condition: service_healthy`` cannot hold the roles back: the test starts the
head, runs compose's own health check of it (``podman healthcheck run``) until
it passes, then starts the other roles, as compose would.
"""

from __future__ import annotations

import io
import os
import secrets
import shutil
import subprocess
import sys
from importlib.metadata import version

import httpx
import pyarrow.parquet as pq
import pytest
import yaml

from tests.service_harness import ROOT, free_port, spec, wait_for

TAG = "coopt:latest"  # docker/compose.yaml's image
PODMAN = str(ROOT / "scripts" / "podman.sh")
COMPOSE = ROOT / "docker" / "compose.yaml"
SPEC = spec(
    "image",
    seeds=[1],
    strategies=[{"name": "single_phase", "budget_per_design": 1.0}],
    total_steps=3_000,
    problem_params={"quantity": 4, "length": 100, "engine": "pymunk"},  # pymunk: rem2d's compiled loop
)

pytestmark = [
    pytest.mark.image,
    pytest.mark.skipif(
        shutil.which("podman") is None or shutil.which("podman-compose") is None,
        reason="podman and podman-compose are not installed (scripts/install-podman.sh installs them, as root)",
    ),
    pytest.mark.skipif(os.geteuid() != 0, reason="the image's stand-in base is made with debootstrap, as root"),
]


def podman(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([PODMAN, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def image() -> str:
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "build_image.py"), "--tag", TAG])
    assert done.returncode == 0, "scripts/build_image.py failed (its output is above)"
    return TAG


def test_the_image_has_rem2ds_compiled_loop_and_evogym(image):
    probe = (
        "import importlib, importlib.metadata, evogym, torch\n"
        "import coopt.envs.rem2d.native as native\n"
        "from coopt.envs.evogym.walker import make_walker\n"
        "native.load()  # the compiled loop, built from the sources beside it\n"
        "env = make_walker(evogym.sample_robot((5, 5))[0])\n"
        "env.reset(seed=1)\n"
        "env.step(env.action_space.sample())\n"
        "print(importlib.import_module(native.MODULE).__file__)\n"
        "print(importlib.metadata.version('evogym'), torch.__version__)\n"
    )
    done = podman("run", "--rm", image, "python", "-c", probe)
    assert done.returncode == 0, done.stderr[-3000:]
    drive, versions = done.stdout.splitlines()[-2:]  # evogym's simulator prints a line of its own before
    assert drive.startswith("/opt/venv/lib/python3.11/site-packages/coopt/envs/rem2d/_drive"), drive
    assert versions.split() == [version("evogym"), "2.13.0+cpu"]  # the set-up's evogym build, CPU torch


def test_a_tiny_coopt_run_finishes_inside_the_image(image, tmp_path):
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(SPEC))
    tmp_path.chmod(0o777)  # the image's user (uid 10001) writes the run's folder there
    done = podman(
        "run",
        "--rm",
        "--shm-size=1g",
        "--volume",
        f"{tmp_path}:/work",
        image,
        "coopt",
        "run",
        "/work/spec.yaml",
        "--out",
        "/work/runs",
        "--workers",
        "1",
        "--quiet",
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    log = pq.read_table(tmp_path / "runs" / "image" / "evaluations.parquet").to_pandas()
    assert len(log) > 0 and log["steps"].sum() <= SPEC["total_steps"]
    assert (tmp_path / "runs" / "image" / "summary.md").exists()


@pytest.fixture
def compose(image, tmp_path):
    """docker/compose.yaml as a project of its own (its containers, network and volume are named
    after it), with one worker; yields the command and its environment, and tears it all down."""
    project = f"coopt-image-{os.getpid()}"
    override = tmp_path / "one-worker.yaml"
    override.write_text(yaml.safe_dump({"services": {"ray-worker": {"deploy": {"replicas": 1}}}}))
    env = {
        **os.environ,
        "RAY_AUTH_TOKEN": secrets.token_hex(16),
        "COOPT_TOKEN": secrets.token_hex(16),
        "COOPT_PORT": str(free_port()),
    }
    command = ["podman-compose", "--podman-path", PODMAN, "-p", project, "-f", str(COMPOSE), "-f", str(override)]
    try:
        yield project, command, env
    finally:
        for name in ("ray-head", "ray-worker", "coordinator"):
            print(f"--- {name}:\n" + podman("logs", "--tail", "40", f"{project}_{name}_1").stderr[-4000:])
        subprocess.run([*command, "down", "--volumes"], env=env, capture_output=True, timeout=300)
        podman("network", "rm", f"{project}_default")


def healthy(container: str) -> bool:
    """compose's health check of the container, run once (podman schedules none here: no systemd)."""
    return podman("healthcheck", "run", container, timeout=60).returncode == 0


def test_the_compose_roles_finish_a_spec_submitted_over_rest(compose, tmp_path):
    project, command, env = compose
    up = [*command, "up", "--detach"]
    subprocess.run([*up, "ray-head"], env=env, check=True, capture_output=True, timeout=300)
    wait_for(lambda: healthy(f"{project}_ray-head_1"), 180, "the ray-head health check", every_s=2)
    subprocess.run(up, env=env, check=True, capture_output=True, timeout=300)
    wait_for(lambda: healthy(f"{project}_coordinator_1"), 300, "the coordinator health check", every_s=2)

    # A coordinator with another token is refused by the cluster, and says which setting is wrong.
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(SPEC))
    tmp_path.chmod(0o755)  # readable by the image's user
    intruder = podman(
        "run",
        "--rm",
        "--network",
        f"{project}_default",
        "--env",
        "RAY_AUTH_TOKEN=not-the-token",
        "--volume",
        f"{tmp_path}:/work:ro",
        TAG,
        *("coopt", "run", "/work/spec.yaml", "--out", "/tmp/runs", "--ray-address", "ray-head:6379"),
    )
    last = intruder.stderr.strip().splitlines()[-1]
    assert intruder.returncode != 0 and last.startswith("coopt: error: --ray-address") and "RAY_AUTH_TOKEN" in last

    url = f"http://127.0.0.1:{env['COOPT_PORT']}"
    body = {**SPEC, "name": "compose"}
    assert httpx.post(f"{url}/experiments", json=body, timeout=120).status_code == 401  # the API's token
    headers = {"Authorization": f"Bearer {env['COOPT_TOKEN']}"}
    created = httpx.post(f"{url}/experiments", json=body, headers=headers, timeout=120)
    assert created.status_code == 201, created.text
    wait_for(
        lambda: httpx.get(f"{url}/experiments/compose", timeout=30).json()["status"] == "finished",
        600,
        "the experiment",
        every_s=2,
    )  # bounds a broken run only
    log = pq.read_table(io.BytesIO(httpx.get(f"{url}/experiments/compose/evaluations.parquet").content)).to_pandas()
    assert len(log) > 0 and log["steps"].sum() <= SPEC["total_steps"]
    workers = httpx.get(f"{url}/workers", timeout=30).json()
    assert {w["node_id"] for w in workers} == set(log["node_id"])  # one node trains: the worker (the head has 0 CPUs)
    assert len(set(log["node_id"])) == 1
