"""A coordinator killed with -9 leaves its local Ray's agents behind; the next start ends exactly those.

What a session started is recorded (pid and start time) in the data folder;
:func:`end_leftovers` kills a recorded process only if it is still that very
process and its recorder is dead, never a process that merely has a recorded
pid, and never anything of a coopt that still runs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess

import psutil

from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS
from coopt.workers.ray_session import RECORD, Recorded, end_leftovers
from tests.gate import Gate, gated
from tests.service_harness import Server, spec, wait_for


def sleeper() -> subprocess.Popen:
    return subprocess.Popen(["sleep", "300"])


def write_record(path, owner: Recorded, processes: list[Recorded]) -> None:
    path.write_text(
        json.dumps({"owner": owner.__dict__, "session": "test", "processes": [p.__dict__ for p in processes]})
    )


def alive(proc: subprocess.Popen) -> bool:
    return proc.poll() is None


def test_only_the_recorded_processes_of_a_dead_owner_are_ended(tmp_path):
    recorded, same_pid_other_start, owner = sleeper(), sleeper(), sleeper()
    try:
        record = tmp_path / RECORD
        entries = [Recorded.of(psutil.Process(recorded.pid)), Recorded(same_pid_other_start.pid, 1.0)]

        write_record(record, Recorded.of(psutil.Process(owner.pid)), entries)
        assert end_leftovers(record) == 0 and alive(recorded)  # its owner still runs: not touched
        assert record.exists()

        owner.kill()
        owner.wait()
        assert end_leftovers(record) == 1
        recorded.wait(5)
        assert not alive(recorded) and alive(same_pid_other_start)
        assert not record.exists()
        assert end_leftovers(record) == 0  # nothing recorded: nothing to do
    finally:
        for proc in (recorded, same_pid_other_start, owner):
            proc.kill()
            proc.wait()


def test_a_coordinator_killed_with_9_has_its_ray_leftovers_ended_by_the_next_start(tmp_path):
    data = tmp_path / "data"
    gate = Gate(tmp_path / "gate")  # shut: the experiment runs until the coordinator is killed
    first = Server(data, "--workers", "1", ALLOW_MODULE_PLUGINS).start()
    try:
        assert first.submit(gated(spec("orphans"), gate)).status_code == 201
        wait_for(lambda: gate.waiting(), 120, "a task held in the gate")
        entries = [Recorded(**p) for p in json.loads((data / RECORD).read_text())["processes"]]
        os.kill(first.process.pid, signal.SIGKILL)  # the coordinator alone, not its process group
        first.process.wait()
        left = [e for e in entries if e.find() is not None]  # some die with it, in their own time

        second = Server(data, "--workers", "1", ALLOW_MODULE_PLUGINS).start()
        try:
            wait_for(lambda: all(e.find() is None for e in left), 30, "the leftovers to be ended")
            # what outlived the coordinator was found and ended by the second start
            assert "leftover processes of a dead local Ray" in second.log.read_text()
        finally:
            second.stop()
    finally:
        first.stop()
