"""What the service costs: the same spec through ``coopt run`` and through ``coopt serve`` + REST.

Prints, side by side:

- throughput (steps per second of the dispatch phase) of ``coopt run`` and of
  the service, and their ratio (target >= 0.95). Both are timed by the same
  probe, a read-only look at the experiment's SQLite file every 10 ms: from
  the first ledger reservation (the first dispatch, after Ray and the actors
  are up) to the status ``finished``; so start-up and the report are left out
  on both sides. Runs alternate, and the ratio is the median of the pairs',
  because the machine is shared; the workers' busy fraction (their tasks'
  wall time over the phase) is printed too, as it moves less with the load;
- latency of ``GET /experiments/{id}`` under 50 concurrent clients while an
  experiment runs, median and p99 (target p99 < 50 ms): clients sending back
  to back (the worst case), and clients polling twice a second like dashboards;
- the coordinator process's peak RSS (target < 300 MB);
- the time from ``kill -9`` of the coordinator to the first task the
  restarted one dispatches (it resumes by itself).

Usage: ``.venv/bin/python benchmarks/service_overhead.py [--repeats 5] [--total-steps 60000]``;
``--repeats 0`` measures only the latency, the memory and the restart (a few minutes less).
Everything runs on loopback, with local Ray and 2 workers, and stops by itself.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import psutil
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopt.services.storage.store import STORE_NAME  # noqa: E402
from tests.service_harness import Server, wait_for  # noqa: E402  (the tests' real-server harness)

WORKERS = 2
CLIENTS = 50
REQUESTS_PER_CLIENT = 100  # back to back: the server's worst case
POLLS_PER_CLIENT = 20  # a dashboard's pace
POLL_PAUSE_S = 0.5


def benchmark_spec(name: str, total_steps: int) -> dict:
    """examples/quick-rem2d.yaml, two seeds and a smaller total: tens of seconds on 2 workers."""
    spec = yaml.safe_load((ROOT / "examples" / "quick-rem2d.yaml").read_text())
    return {**spec, "name": name, "seeds": 2, "total_steps": total_steps}


def dispatch_window(database: Path, stop: threading.Event) -> tuple[float, float]:
    """(first reservation, status finished) as seen from outside, polling every 10 ms."""
    while not database.exists():
        time.sleep(0.01)
    conn = sqlite3.connect(f"file:{database}?mode=ro", uri=True)
    first = None
    while not stop.is_set():
        try:
            if first is None and conn.execute("SELECT 1 FROM ledger LIMIT 1").fetchone():
                first = time.perf_counter()
            status = conn.execute("SELECT value FROM meta WHERE key = 'status'").fetchone()
            if first is not None and status == ("finished",):
                return first, time.perf_counter()
        except sqlite3.OperationalError:  # tables not created yet
            pass
        time.sleep(0.01)
    raise RuntimeError("stopped before the experiment finished")


@dataclass(frozen=True)
class Pass:
    """One experiment's dispatch phase: steps per second, and how busy it kept the workers."""

    steps_per_s: float
    utilisation: float  # sum of the tasks' wall time / (workers x the phase's length)


def measured(database: Path, first: float, end: float) -> Pass:
    with sqlite3.connect(f"file:{database}?mode=ro", uri=True) as conn:
        steps = conn.execute("SELECT SUM(used) FROM ledger").fetchone()[0]
        busy = conn.execute("SELECT SUM(wall_s) FROM evaluations").fetchone()[0]
    return Pass(steps / (end - first), busy / (WORKERS * (end - first)))


def through_run(spec: dict, work: Path) -> Pass:
    path = work / f"{spec['name']}.yaml"
    path.write_text(yaml.safe_dump(spec))
    out = work / "run-out"
    env = {**os.environ, "RAY_AUTH_MODE": "disabled", "MPLBACKEND": "Agg"}
    stop = threading.Event()
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coopt.services.cli",
            "run",
            str(path),
            "--out",
            str(out),
            "--workers",
            str(WORKERS),
            "--quiet",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        first, end = dispatch_window(out / spec["name"] / STORE_NAME, stop)
    finally:
        stop.set()
        process.wait()
    return measured(out / spec["name"] / STORE_NAME, first, end)


def through_serve(server: Server, spec: dict) -> Pass:
    stop = threading.Event()
    response = server.submit(spec)
    assert response.status_code == 201, response.text
    database = server.data / spec["name"] / STORE_NAME
    try:
        first, end = dispatch_window(database, stop)
    finally:
        stop.set()
    return measured(database, first, end)


async def load(port: int, experiment_id: str, requests: int, pause_s: float) -> list[float]:
    """50 clients on keep-alive connections, each GETting the experiment's status, waiting for
    the answer, pausing ``pause_s``, and again. The client is raw asyncio streams, so that
    what is timed is the server, not a client library competing for the same two cores."""
    request = f"GET /experiments/{experiment_id} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode()
    latencies: list[float] = []

    async def one_client() -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            for _ in range(requests):
                start = time.perf_counter()
                writer.write(request)
                head = await reader.readuntil(b"\r\n\r\n")
                assert head.startswith(b"HTTP/1.1 200"), head
                length = next(
                    int(line.split(b":")[1])
                    for line in head.split(b"\r\n")
                    if line.lower().startswith(b"content-length")
                )
                await reader.readexactly(length)
                latencies.append(time.perf_counter() - start)
                await asyncio.sleep(pause_s)
        finally:
            writer.close()

    await asyncio.gather(*(one_client() for _ in range(CLIENTS)))
    return latencies


def percentiles(latencies: list[float]) -> tuple[float, float]:
    ordered = sorted(latencies)
    return ordered[len(ordered) // 2] * 1e3, ordered[max(0, int(len(ordered) * 0.99) - 1)] * 1e3


def peak_rss(pid: int, stop: threading.Event, peak: list[int]) -> None:
    process = psutil.Process(pid)
    while not stop.is_set():
        peak[0] = max(peak[0], process.memory_info().rss)
        time.sleep(0.05)


def restart_to_first_task(server: Server, spec: dict) -> tuple[float, float]:
    """kill -9 mid-run, restart at once: (seconds to /healthz, seconds to the first resumed task)."""
    assert server.submit(spec).status_code == 201
    wait_for(lambda: server.status(spec["name"])["evaluations"] >= 20, 300, "rows before the kill")
    server.kill()
    killed = time.perf_counter()
    server.start()
    healthy = time.perf_counter() - killed
    for kind, _, _ in server.events(spec["name"]):
        if kind == "task_started":
            return healthy, time.perf_counter() - killed
    raise RuntimeError("the restarted coordinator dispatched nothing")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="alternating run/serve pairs (the machine is shared)")
    parser.add_argument("--total-steps", type=int, default=60_000)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="coopt-bench-") as tmp:
        work = Path(tmp)
        server = Server(work / "serve-data", "--workers", str(WORKERS)).start()
        try:
            pairs = []
            for i in range(args.repeats):
                run = through_run(benchmark_spec(f"run-{i}", args.total_steps), work)
                serve = through_serve(server, benchmark_spec(f"serve-{i}", args.total_steps))
                pairs.append((run, serve))
                print(
                    f"pair {i + 1}: coopt run {run.steps_per_s:,.0f} steps/s ({run.utilisation:.1%} busy),"
                    f" coopt serve {serve.steps_per_s:,.0f} steps/s ({serve.utilisation:.1%} busy)",
                    flush=True,
                )

            latency_spec = benchmark_spec("latency", 10 * args.total_steps)  # outlasts the load
            assert server.submit(latency_spec).status_code == 201
            wait_for(lambda: server.status("latency")["evaluations"] >= 5, 120, "the latency experiment to run")
            stop, peak = threading.Event(), [0]
            sampler = threading.Thread(target=peak_rss, args=(server.process.pid, stop, peak))
            sampler.start()
            saturating = asyncio.run(load(server.port, "latency", REQUESTS_PER_CLIENT, pause_s=0.0))
            polling = asyncio.run(load(server.port, "latency", POLLS_PER_CLIENT, pause_s=POLL_PAUSE_S))
            still_running = server.status("latency")["status"] == "running"
            stop.set()
            sampler.join()
            server.http.post("/experiments/latency/cancel")

            healthy, first_task = restart_to_first_task(server, benchmark_spec("crash", 10 * args.total_steps))
        finally:
            server.stop()

    def median(values: list[float], form: str) -> str:
        return format(statistics.median(values), form) if values else "-"

    run_rate = median([run.steps_per_s for run, _ in pairs], ",.0f")
    serve_rate = median([serve.steps_per_s for _, serve in pairs], ",.0f")
    ratio = median([serve.steps_per_s / run.steps_per_s for run, serve in pairs], ".3f")
    busy_ratio = median([serve.utilisation / run.utilisation for run, serve in pairs], ".3f")
    p50, p99 = percentiles(saturating)
    poll50, poll99 = percentiles(polling)
    rows = [
        ("throughput, coopt run (steps/s, median)", run_rate, ""),
        ("throughput, coopt serve + REST (steps/s, median)", serve_rate, ""),
        ("throughput ratio serve / run (median of pairs)", ratio, ">= 0.95"),
        ("workers' busy fraction ratio serve / run (median of pairs)", busy_ratio, ""),
        (f"GET /experiments/{{id}} p50, {CLIENTS} clients back to back (ms)", f"{p50:.1f}", ""),
        (f"GET /experiments/{{id}} p99, {CLIENTS} clients back to back (ms)", f"{p99:.1f}", "< 50"),
        (f"GET /experiments/{{id}} p50, {CLIENTS} clients polling every {POLL_PAUSE_S:g} s (ms)", f"{poll50:.1f}", ""),
        (
            f"GET /experiments/{{id}} p99, {CLIENTS} clients polling every {POLL_PAUSE_S:g} s (ms)",
            f"{poll99:.1f}",
            "< 50",
        ),
        ("  requests timed / experiment still running", f"{len(saturating) + len(polling)} / {still_running}", ""),
        ("coordinator peak RSS (MB)", f"{peak[0] / 2**20:.0f}", "< 300"),
        ("kill -9 -> restarted coordinator answers (s)", f"{healthy:.1f}", ""),
        ("kill -9 -> first resumed task (s)", f"{first_task:.1f}", ""),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"\n{'measure':<{width}}  {'value':>14}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>14}  {target}")


if __name__ == "__main__":
    main()
