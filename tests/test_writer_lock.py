"""One writer per experiment, enforced by the OS, between real processes.

A ``coopt run`` holds its experiment's lock from before it writes anything;
it is frozen (SIGSTOP) while the lock is held, so that the test can tell what
a second process writes from what the first does. Its episodes wait at a gate
that stays shut (tests/gate.py), so it cannot finish before it is frozen. A second ``coopt run`` or
a ``coopt serve`` meets the lock; ``kill -9`` of the holder frees it.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import yaml

from coopt.services.experiment.runner import open_store
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, validate
from coopt.services.storage.store import writer_lock
from tests.gate import Gate, gated
from tests.service_harness import ROOT, TINY, Server, free_port, spec, wait_for

QUICK = spec("busy", seeds=[1], strategies=[TINY["strategies"][0]], total_steps=3_000)
ENV = {**os.environ, "RAY_AUTH_MODE": "disabled", "MPLBACKEND": "Agg"}


def coopt(*args: str, **popen: object) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "coopt.services.cli", *args],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )


def frozen_writer(experiment: dict, out: Path, tmp_path: Path) -> subprocess.Popen:
    """``coopt run`` in a session of its own, stopped as soon as it holds the experiment's lock."""
    path = tmp_path / f"{experiment['name']}.yaml"
    path.write_text(yaml.safe_dump(experiment, sort_keys=False))  # as stored: a spec compares as written
    writer = coopt("run", str(path), "--out", str(out), "--workers", "1", "--quiet", start_new_session=True)
    lock = out / experiment["name"] / "state.sqlite.lock"

    def holds() -> bool:
        assert writer.poll() is None, writer.communicate()
        return lock.is_file() and lock.read_text().strip() == str(writer.pid)

    wait_for(holds, 120, "coopt run to take the lock", every_s=0.01)
    os.killpg(writer.pid, signal.SIGSTOP)
    assert writer.poll() is None, writer.communicate()  # stopped holding it, not exited
    return writer


def kill_9(writer: subprocess.Popen) -> None:
    os.killpg(writer.pid, signal.SIGKILL)  # the writer, and Ray's processes if it got that far
    writer.communicate()


def snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_a_second_coopt_run_is_refused_at_once_writes_nothing_and_kill_9_frees_the_lock(tmp_path):
    out = tmp_path / "runs"
    first = frozen_writer(gated(QUICK, Gate(tmp_path / "gate")), out, tmp_path)
    try:
        before = snapshot(out / "busy")
        second = coopt("run", str(tmp_path / "busy.yaml"), "--out", str(out), "--workers", "1", "--quiet")
        _, stderr = second.communicate(timeout=120)
        assert second.returncode == 2
        assert stderr.strip().splitlines() == [
            f"coopt: error: {out / 'busy'}: another process is writing this experiment (pid {first.pid})"
        ]
        assert snapshot(out / "busy") == before
    finally:
        kill_9(first)
    writer_lock(out / "busy" / "state.sqlite").release()  # free: taken and given back at once


def test_coopt_serve_skips_a_folder_being_written_refuses_a_second_coordinator_and_its_deletion(tmp_path):
    data = tmp_path / "data"
    shut = Gate(tmp_path / "gate")
    busy = frozen_writer(gated(QUICK, shut), data, tmp_path)
    later = gated(spec("later", **{k: QUICK[k] for k in ("seeds", "strategies", "total_steps")}), shut)
    open_store(validate(later), data).close()  # left incomplete, as by a stopped `coopt run`
    server = Server(data, ALLOW_MODULE_PLUGINS).start()
    resumed = None
    try:
        assert [e["id"] for e in server.http.get("/experiments").json()] == ["later"]
        assert f"skipping {data / 'busy'}: another process is writing this experiment (pid {busy.pid})" in (
            server.log.read_text()
        )

        second = coopt("serve", "--data", str(data), "--port", str(free_port()))
        _, stderr = second.communicate(timeout=120)
        assert second.returncode == 2
        assert stderr.strip().splitlines() == [
            f"coopt: error: --data: {data} is served by another coordinator (pid {server.process.pid})"
        ]

        resumed = frozen_writer(later, data, tmp_path)  # `coopt run` resumes the incomplete one
        refused = server.http.delete("/experiments/later")
        assert refused.status_code == 409
        assert refused.json()["detail"] == (
            f"status: experiment 'later' is incomplete, but {data / 'later'}: another process is writing"
            f" this experiment (pid {resumed.pid})"
        )
        assert (data / "later" / "state.sqlite").is_file()
        kill_9(resumed)
        assert server.http.delete("/experiments/later").status_code == 204
        assert not (data / "later").exists()
    finally:
        if resumed is not None and resumed.returncode is None:
            kill_9(resumed)
        server.stop()
        kill_9(busy)
