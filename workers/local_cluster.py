"""A real multi-node Ray cluster on this machine: ``ray start --head`` plus worker nodes.

Each node is a separate ``ray start`` with its own ports, so it has its own
raylet and worker processes, and losing a node can be simulated honestly by
killing that node's processes by PID. Used by the cluster tests and the
scale-out benchmark; handy for trying ``--ray-address`` before a real cluster.

Stopping never calls ``ray stop``, which would take down every Ray on the
machine: only this cluster's own processes are killed.

The cluster uses Ray's token authentication, as a real one should: every
node is started with ``RAY_AUTH_MODE=token`` and the cluster's own random
``RAY_AUTH_TOKEN``; a process that joins it (``coopt run --ray-address``)
needs :attr:`LocalCluster.env`.
"""

from __future__ import annotations

import os
import random
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import psutil

RAY = str(Path(sys.executable).with_name("ray"))


def free_port() -> int:
    return free_ports(1)[0]


def free_ports(n: int) -> list[int]:
    """``n`` distinct free ports: held open together while the OS picks them, since ports
    picked one after another can repeat (a node once got the same port for two components)."""
    sockets = [socket.socket() for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


@dataclass
class Node:
    """One ``ray start``: the processes it launched, found through its process group."""

    pgid: int
    raylet_pid: int

    def processes(self) -> list[psutil.Process]:
        found: dict[int, psutil.Process] = {}
        for proc in psutil.process_iter(["pid"]):
            try:
                if os.getpgid(proc.pid) == self.pgid:
                    found[proc.pid] = proc
            except (ProcessLookupError, psutil.Error):
                continue
        try:
            raylet = psutil.Process(self.raylet_pid)
            for child in [raylet, *raylet.children(recursive=True)]:
                found[child.pid] = child
        except psutil.Error:
            pass
        return list(found.values())

    def kill(self) -> None:
        """SIGKILL every process of this node: raylet, agents and its workers."""
        for proc in self.processes():
            try:
                proc.send_signal(signal.SIGKILL)
            except psutil.Error:
                pass


class LocalCluster:
    """``with LocalCluster() as c: c.add_node(); ... c.address``"""

    def __init__(self, head_cpus: int = 1) -> None:
        self.temp_dir = Path(tempfile.mkdtemp(prefix="coopt-ray-"))
        self.token = secrets.token_hex(16)
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.nodes: list[Node] = []
        self._start(
            ["--head", f"--port={self.port}", f"--temp-dir={self.temp_dir}", "--include-dashboard=false"], head_cpus
        )

    @property
    def env(self) -> dict[str, str]:
        """The environment of a process that talks to this cluster: token authentication on, its token."""
        return {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": self.token}

    def add_node(self, cpus: int = 1) -> Node:
        return self._start([f"--address={self.address}"], cpus)

    def _start(self, role: list[str], cpus: int) -> Node:
        # Worker ports come from below the ephemeral range, where free_port() never lands.
        low = random.randrange(12000, 30000, 200)
        node_manager_port, *others = free_ports(6)
        components = (
            "object-manager",
            "dashboard-agent-listen",
            "dashboard-agent-grpc",
            "metrics-export",
            "runtime-env-agent",
        )
        ports = [
            f"--node-manager-port={node_manager_port}",
            *(f"--{component}-port={port}" for component, port in zip(components, others)),
            f"--min-worker-port={low}",
            f"--max-worker-port={low + 199}",
        ]
        proc = subprocess.Popen(
            [RAY, "start", *role, f"--num-cpus={cpus}", "--disable-usage-stats", *ports],
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        out, _ = proc.communicate(timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"ray start failed:\n{out}")
        flag = f"--node_manager_port={node_manager_port}"
        raylets = [
            p.pid
            for p in psutil.process_iter(["name", "cmdline"])
            if p.info["name"] == "raylet" and flag in (p.info["cmdline"] or [])
        ]
        if len(raylets) != 1:
            raise RuntimeError(f"expected one raylet with {flag}, found {len(raylets)}")
        node = Node(pgid=proc.pid, raylet_pid=raylets[0])
        self.nodes.append(node)
        return node

    def wait_for_cpus(self, cpus: int, timeout: float = 60.0) -> None:
        """Block until the cluster reports ``cpus`` CPUs alive (asks with ``ray status``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            status = subprocess.run(
                [RAY, "status", f"--address={self.address}"],
                capture_output=True,
                text=True,
                env=self.env,
            ).stdout
            if f"/{cpus}.0 CPU" in status:
                return
            time.sleep(1)
        raise TimeoutError(f"cluster did not reach {cpus} CPUs")

    def stop(self) -> None:
        for node in reversed(self.nodes):
            node.kill()
        self.nodes.clear()

    def __enter__(self) -> LocalCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
