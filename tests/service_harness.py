"""A real coordinator for the service tests: ``coopt serve`` in its own process.

The server runs as a subprocess on a free loopback port, in a session of its
own (so ``kill -9`` is a real crash of that one process, and the Ray
processes it leaves behind, whose agents outlive a killed driver, are ended
by their process group afterwards), with real Ray and real SQLite/Parquet.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from io import BytesIO
from pathlib import Path
from typing import Any

import httpx
import pandas as pd
import pyarrow.parquet as pq

from coopt.services.storage.evaluation_log import TIMING_COLUMNS

ROOT = Path(__file__).resolve().parents[1]

# The smallest experiment that exercises every phase: two strategies (one retraining) x two seeds.
TINY = {
    "name": "tiny",
    "problem": "rem2d",
    "total_steps": 6_000,
    "seeds": [1, 2],
    "strategies": [
        {"name": "single_phase", "budget_per_design": 1.0},
        {"name": "retrain_every_new_best", "budget_per_design": 0.5},
    ],
    "problem_params": {"quantity": 6, "length": 100},
    "search_params": {"population": 4},
}


def spec(name: str, **changes: Any) -> dict[str, Any]:
    return {**TINY, "name": name, **changes}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str, every_s: float = 0.05) -> Any:
    """``predicate()``'s first true value. Only for what must come (a run's end, a server's start):
    ``timeout_s`` bounds a broken run, generously, and is never what a test measures."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


def rows(parquet: bytes | Path) -> pd.DataFrame:
    """A log's rows without the columns that depend on where and how fast tasks ran."""
    source = BytesIO(parquet) if isinstance(parquet, bytes) else parquet
    return pq.read_table(source).to_pandas().drop(columns=list(TIMING_COLUMNS))


class Server:
    def __init__(self, data: Path, *args: str, host: str = "127.0.0.1", env: dict[str, str] | None = None) -> None:
        self.data = Path(data)
        self.args = args
        self.host = host
        self.port = free_port()
        inherited = {k: v for k, v in os.environ.items() if k != "COOPT_TOKEN"}
        self.env = {**inherited, "RAY_AUTH_MODE": "disabled", "MPLBACKEND": "Agg", **(env or {})}
        self.log = self.data.with_name(self.data.name + ".log")
        self.process: subprocess.Popen | None = None
        self._groups: list[int] = []
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=30.0)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 300.0) -> Server:
        command = [
            sys.executable,
            "-m",
            "coopt.services.cli",
            "serve",
            "--host",
            self.host,
            "--port",
            str(self.port),
            "--data",
            str(self.data),
            *self.args,
        ]
        with open(self.log, "ab") as log:
            self.process = subprocess.Popen(
                command, cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        self._groups.append(self.process.pid)
        wait_for(self._healthy, timeout_s, f"the server to answer /healthz (log: {self.log})", every_s=0.1)
        return self

    def _healthy(self) -> bool:
        if self.process is not None and self.process.poll() is not None:
            raise AssertionError(f"server exited with {self.process.returncode}:\n{self.log.read_text()[-3000:]}")
        try:
            return self.http.get("/healthz").status_code == 200
        except httpx.HTTPError:
            return False

    def kill(self) -> None:
        """``kill -9`` the coordinator process alone: a crash, mid-whatever it was doing."""
        assert self.process is not None
        os.kill(self.process.pid, signal.SIGKILL)
        self.process.wait()
        self._end_leftovers()

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._end_leftovers()
        self.http.close()

    def _end_leftovers(self) -> None:
        for group in self._groups:
            try:
                os.killpg(group, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self._groups.clear()

    # ---- API helpers -----------------------------------------------------------

    def submit(self, body: dict[str, Any], **headers: str) -> httpx.Response:
        return self.http.post("/experiments", json=body, headers=headers)

    def status(self, experiment_id: str) -> dict[str, Any]:
        response = self.http.get(f"/experiments/{experiment_id}")
        response.raise_for_status()
        return response.json()

    def wait_status(self, experiment_id: str, status: str, timeout_s: float = 600.0) -> dict[str, Any]:
        def reached() -> dict[str, Any] | None:
            current = self.status(experiment_id)
            assert current["status"] in ("running", status), current
            return current if current["status"] == status else None

        return wait_for(reached, timeout_s, f"{experiment_id} to be {status}", every_s=0.1)

    def events(self, experiment_id: str, last_event_id: str | None = None) -> Iterator[tuple[str, str | None, dict]]:
        """``(kind, id, data)`` of the SSE stream until the server ends it."""
        headers = {"Last-Event-ID": last_event_id} if last_event_id else {}
        with self.http.stream(
            "GET", f"/experiments/{experiment_id}/events", headers=headers, timeout=120.0
        ) as response:
            assert response.status_code == 200, response.read()
            kind, event_id, data = None, None, []
            for line in response.iter_lines():
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("id:"):
                    event_id = line[3:].strip()
                elif line.startswith("data:"):
                    data.append(line[5:].strip())
                elif not line and data:
                    yield kind, event_id, json.loads("\n".join(data))["data"]
                    kind, event_id, data = None, None, []

    def parquet(self, experiment_id: str) -> bytes:
        response = self.http.get(f"/experiments/{experiment_id}/evaluations.parquet")
        response.raise_for_status()
        return response.content


def check_ledger(status: dict[str, Any], log: pd.DataFrame) -> None:
    """The ledger is exact: nothing reserved, and every run's used steps are its rows' steps."""
    assert status["steps_reserved"] == 0
    assert log.task_id.is_unique
    steps = log.groupby("run_id").steps.sum()
    for run in status["runs"]:
        assert run["ledger"]["reserved"] == 0
        assert run["ledger"]["used"] == steps.get(run["run_id"], 0) <= run["ledger"]["total"]
