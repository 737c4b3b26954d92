"""docker/: the Dockerfile lints clean, compose has the roles it promises, and
every command in compose runs here, outside Docker, as a real cluster.

There is no Docker engine on these machines, so here the compose roles are
started as plain processes (tests/test_image.py, outside ``make test``, runs them
as containers with podman), with per-machine substitutions only: loopback instead of
0.0.0.0, free ports instead of 6379/8000, a temp folder instead of /data.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import psutil
import yaml

from coopt.workers.local_cluster import free_port

DOCKER = Path(__file__).parents[1] / "docker"
COMPOSE = yaml.safe_load((DOCKER / "compose.yaml").read_text())
SERVICES = COMPOSE["services"]
BIN = Path(sys.executable).parent


def test_dockerfile_lints_clean():
    done = subprocess.run([str(BIN / "hadolint"), str(DOCKER / "Dockerfile")], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_dockerfile_is_slim_python_311_cpu_torch_with_an_evogym_stage_and_a_non_root_user():
    text = (DOCKER / "Dockerfile").read_text()
    assert "python:3.11-slim" in text
    assert "torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu" in text
    assert "AS evogym" in text and "scripts/build_evogym.py" in text
    users = [line.split()[1] for line in text.splitlines() if line.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")


def test_compose_has_head_scalable_workers_and_a_guarded_coordinator():
    assert set(SERVICES) == {"ray-head", "ray-worker", "coordinator"}
    worker = SERVICES["ray-worker"]
    assert "container_name" not in worker and "ports" not in worker  # so --scale works
    assert worker["depends_on"]["ray-head"]["condition"] == "service_healthy"
    coordinator = SERVICES["coordinator"]
    assert all(p.startswith("127.0.0.1:") for p in coordinator["ports"])
    assert coordinator["environment"]["COOPT_TOKEN"].startswith("${COOPT_TOKEN")
    assert any(v.endswith(":/data") for v in coordinator["volumes"])
    # a Ray driver needs a node on its own host: the coordinator's container joins with no CPUs first
    assert coordinator["command"][2].startswith("ray start --address=ray-head:6379 --num-cpus=0")
    for name in ("ray-head", "coordinator"):
        assert SERVICES[name]["healthcheck"]["test"][0] == "CMD"


def test_the_cluster_launcher_config_is_valid_for_ray_and_uses_the_image_and_the_token():
    import jsonschema
    import ray.autoscaler

    schema = json.loads((Path(ray.autoscaler.__file__).parent / "ray-schema.json").read_text())
    config = yaml.safe_load((DOCKER / "ray-cluster.yaml").read_text())
    jsonschema.validate(config, schema)
    assert config["docker"]["image"] == COMPOSE["x-image"]["image"]
    assert "--env-file=/etc/coopt/ray.env" in config["docker"]["run_options"]
    assert all(
        "ray stop" not in command for command in config["head_start_ray_commands"] + config["worker_start_ray_commands"]
    )


def test_every_role_joins_the_ray_cluster_with_one_shared_token():
    for name, service in SERVICES.items():
        env = service["environment"]
        assert env["RAY_AUTH_MODE"] == "token", name
        assert env["RAY_AUTH_TOKEN"].startswith("${RAY_AUTH_TOKEN:?"), name  # required, never a default


def role(service: str) -> list[str]:
    """A role's command; of the coordinator's ``sh -c "ray start ... && exec coopt serve ..."``, the
    last step only: here the head's node is on the coordinator's machine, so it joins no node of its own
    (tests/test_image.py runs the whole command, in containers)."""
    argv = SERVICES[service]["command"]
    if argv[:2] == ["sh", "-c"]:
        argv = shlex.split(argv[2].rsplit("&& exec ", 1)[1])
    return argv


def local(argv: list[str], ray_port: int, api_port: int, data: Path) -> list[str]:
    """A compose command with this machine's substitutions."""
    out = []
    for arg in argv:
        arg = arg.replace("ray-head:6379", f"127.0.0.1:{ray_port}").replace("127.0.0.1:6379", f"127.0.0.1:{ray_port}")
        arg = {
            "--port=6379": f"--port={ray_port}",
            "0.0.0.0": "127.0.0.1",
            "8000": str(api_port),
            "/data": str(data),
        }.get(arg, arg)
        arg = arg.replace("127.0.0.1:8000", f"127.0.0.1:{api_port}")
        out.append(arg)
    program = BIN / out[0]
    return [str(program) if program.exists() else out[0], *out[1:]]


def ray_ports() -> list[str]:
    """Ports a second Ray on one machine must not share with the first."""
    low = 12000 + 200 * (os.getpid() % 80)
    return [
        f"--node-manager-port={free_port()}",
        f"--object-manager-port={free_port()}",
        f"--dashboard-agent-listen-port={free_port()}",
        f"--dashboard-agent-grpc-port={free_port()}",
        f"--metrics-export-port={free_port()}",
        f"--runtime-env-agent-port={free_port()}",
        f"--min-worker-port={low}",
        f"--max-worker-port={low + 199}",
    ]


def kill_tree(proc: subprocess.Popen) -> None:
    try:
        family = [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]
    except psutil.Error:
        family = []
    for p in family:
        try:
            p.send_signal(signal.SIGKILL)
        except psutil.Error:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def wait_for(check, what: str, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.5)
    raise TimeoutError(what)


def passes(argv: list[str], env: dict) -> bool:
    return subprocess.run(argv, env=env, capture_output=True).returncode == 0


def test_the_compose_roles_run_outside_docker(tmp_path):
    ray_port, api_port = free_port(), free_port()
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": "ray-secret", "COOPT_TOKEN": "compose-secret"}
    env.update({k: str(v) for k, v in SERVICES["coordinator"]["environment"].items() if not str(v).startswith("${")})
    # Ray's socket paths must stay short (unix sockets), so not under tmp_path.
    temp = [f"--temp-dir={tempfile.mkdtemp(prefix='coopt-compose-')}"]
    head = local(role("ray-head"), ray_port, api_port, tmp_path)
    worker = local(role("ray-worker"), ray_port, api_port, tmp_path)
    coordinator = local(role("coordinator"), ray_port, api_port, tmp_path / "data")
    started: list[subprocess.Popen] = []

    def start(argv):
        started.append(
            subprocess.Popen(
                argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
            )
        )

    try:
        start([*head, *temp, *ray_ports()])
        head_check = local(SERVICES["ray-head"]["healthcheck"]["test"][1:], ray_port, api_port, tmp_path)
        wait_for(lambda: passes(head_check, env), "the ray-head health check")
        start([*worker, *ray_ports(), "--num-cpus=1"])
        start(coordinator)
        api_check = local(SERVICES["coordinator"]["healthcheck"]["test"][1:], ray_port, api_port, tmp_path)
        wait_for(lambda: passes(api_check, env), "the coordinator health check")
        url = f"http://127.0.0.1:{api_port}"
        spec = {
            "name": "compose",
            "problem": "rem2d",
            "total_steps": 3000,
            "seeds": 1,
            "strategies": [{"name": "single_phase", "budget_per_design": 1.0}],
            "problem_params": {"quantity": 4, "length": 100},
            "search_params": {"population": 4},
        }
        # the first submission imports the problem's simulators in the coordinator: allow for a slow machine
        assert httpx.post(f"{url}/experiments", json=spec, timeout=60).status_code == 401  # the token guards changes
        headers = {"Authorization": "Bearer compose-secret"}
        assert httpx.post(f"{url}/experiments", json=spec, headers=headers, timeout=60).status_code == 201
        wait_for(
            lambda: httpx.get(f"{url}/experiments/compose").json()["status"] == "finished",
            "the experiment",
            timeout=600,
        )  # bounds a broken run only
        workers = httpx.get(f"{url}/workers").json()
        assert workers and all(w["node_id"] for w in workers)  # trainers live on the worker node (head has 0 CPUs)
    finally:
        for proc in reversed(started):
            kill_tree(proc)
