"""Slow design searches in processes apart from the coordinator's loop.

A search whose ask/tell costs more than a dispatch (``Search.slow``: MCTS,
milliseconds of rollouts per design) would hold up every run's dispatch while
it thinks, if it ran on the coordinator's loop. So the coordinator runs such
searches in *search hosts*: child processes, each holding the searches of some
runs (a process of its own per run up to ``processes``, the coordinator
machine's cores by default; beyond that runs share them, fewest searches
first, so the RoboGrammar preset's 240 MCTS runs cost a few interpreters, not 240). The
coordinator sends a request (the fitnesses to tell, the budget used) and
collects the batch later; meanwhile its loop dispatches the other runs' tasks
(:class:`~coopt.strategies.run.SearchApart`, and the dispatcher waits on the
hosts' pipes beside the workers).

The state is still the coordinator's. A host builds each search exactly as
the engine would (the same problem, parameters and seeded generator) and is
asked the same calls in the same order, so it answers the same designs; and
nothing of it needs storing: a coordinator that restarts replays the stored
results (:mod:`coopt.services.experiment.engine`) through a new host, which
reaches the same state. A host ends when the coordinator closes it or dies
(its pipe reaches end of file); one that dies under a run fails that run's
experiment with a message naming it, and the next run opened gets a new host.

A host is a fresh interpreter (``python -m`` this module, in a session of its
own: not forked, as the coordinator holds Ray's threads, and not
multiprocessing's spawn, which would run the caller's main script again) on
one end of a socket pair, with the coordinator's ``sys.path`` so a
``module:Class`` search or problem imports there too; it imports only the
problem and the search.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from coopt.envs.base import Design


@dataclass(frozen=True)
class SearchSpec:
    """What builds a run's search, as the engine builds it."""

    search: str
    search_params: dict[str, Any]
    problem: str
    problem_params: dict[str, Any]
    seed: int  # the search generator's (derive_seed(run seed, 0))


@dataclass(frozen=True)
class _Answer:
    key: int
    batch: list[Design] | None
    error: str | None = None


class SearchFailed(RuntimeError):
    """A search apart raised, or its host ended under it."""


def _serve(conn: Connection) -> None:
    """A host's loop: build, ask and close searches as the coordinator says, until its pipe ends."""
    import numpy as np

    from coopt.envs.registry import make_problem
    from coopt.strategies.search import make_search

    problems: dict[tuple[str, str], Any] = {}  # shared by runs of one experiment, as in the engine
    searches: dict[int, Any] = {}
    while True:
        try:
            kind, key, *args = conn.recv()
        except (EOFError, OSError):  # the coordinator closed its end or died
            return
        try:
            if kind == "open":
                spec: SearchSpec = args[0]
                where = (spec.problem, json.dumps(spec.problem_params, sort_keys=True))
                if where not in problems:
                    problems[where] = make_problem(spec.problem, spec.problem_params)
                rng = np.random.default_rng(spec.seed)
                searches[key] = make_search(spec.search, problems[where], rng, spec.search_params)
            elif kind == "ask":
                told, budget_used = args
                search = searches[key]
                if told is not None:
                    search.tell(told)
                conn.send(_Answer(key, search.ask(budget_used)))
            elif kind == "close":
                searches.pop(key, None)
        except Exception as error:  # noqa: BLE001 - sent back to the run it belongs to
            searches.pop(key, None)
            conn.send(_Answer(key, None, f"{type(error).__name__}: {error}"))


@dataclass
class _Host:
    process: subprocess.Popen
    conn: Connection
    searches: int = 0
    answers: dict[int, _Answer] = field(default_factory=dict)

    def collect(self) -> None:
        """Take every answer already in the pipe (they may be other runs')."""
        try:
            while self.conn.poll():
                answer = self.conn.recv()
                self.answers[answer.key] = answer
        except (EOFError, OSError) as error:
            code = self.process.poll()
            raise SearchFailed(f"the search host (pid {self.process.pid}) ended, exit code {code}") from error


class RemoteSearch:
    """One run's search in a host: a :class:`~coopt.strategies.run.SearchApart`."""

    def __init__(self, host: _Host, key: int, label: str) -> None:
        self._host, self._key, self._label = host, key, label
        self._open = True

    @property
    def pid(self) -> int:
        """The process id of its host."""
        return self._host.process.pid

    @property
    def waitable(self) -> Connection:
        """What becomes readable when the answer may be in (``multiprocessing.connection.wait``)."""
        return self._host.conn

    @property
    def answered(self) -> bool:
        """Whether the answer is in (or the host ended: then ``answer`` raises)."""
        try:
            self._host.collect()
        except SearchFailed:
            return True
        return self._key in self._host.answers

    def request(self, told: list[float] | None, budget_used: float) -> None:
        self._send("ask", told, budget_used)

    def answer(self) -> list[Design] | None:
        try:
            self._host.collect()
        except SearchFailed as error:
            raise SearchFailed(f"{self._label}: {error}") from error
        answer = self._host.answers.pop(self._key, None)
        if answer is None:
            return None
        if answer.error is not None:
            raise SearchFailed(f"{self._label}: the search raised {answer.error}")
        return answer.batch

    def close(self) -> None:
        """Free the search in its host (a finished or stopped run)."""
        if self._open:
            self._open = False
            self._host.searches -= 1
            self._host.answers.pop(self._key, None)
            if self._host.process.poll() is None:
                self._send("close")

    def _send(self, kind: str, *args: Any) -> None:
        try:
            self._host.conn.send((kind, self._key, *args))
        except (BrokenPipeError, OSError) as error:
            raise SearchFailed(f"{self._label}: the search host (pid {self._host.process.pid}) ended") from error


class SearchHosts:
    """The coordinator's search hosts: at most ``processes`` (default: this machine's cores), started
    as runs need them and ended by :meth:`close`."""

    def __init__(self, processes: int | None = None) -> None:
        self.processes = max(1, processes or os.cpu_count() or 1)
        self._hosts: list[_Host] = []
        self._serial = 0

    def open(self, spec: SearchSpec, label: str) -> RemoteSearch:
        """A new search built from ``spec`` in the host with the fewest searches (a new host while
        every host has some and there are fewer than ``processes``); ``label`` names its run in errors."""
        self._hosts = [host for host in self._hosts if host.process.poll() is None]
        if len(self._hosts) < self.processes and all(host.searches for host in self._hosts):
            self._hosts.append(self._start())
        host = min(self._hosts, key=lambda h: h.searches)
        self._serial += 1
        search = RemoteSearch(host, self._serial, label)
        search._send("open", spec)
        host.searches += 1
        return search

    def close(self) -> None:
        """End every host (their searches with them)."""
        for host in self._hosts:
            host.conn.close()  # the host sees end of file and returns
        for host in self._hosts:
            try:
                host.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                host.process.kill()
                host.process.wait()
        self._hosts.clear()

    def __enter__(self) -> SearchHosts:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start(self) -> _Host:
        ours, theirs = socket.socketpair()
        with theirs:
            process = subprocess.Popen(
                [sys.executable, "-m", __name__, str(theirs.fileno()), json.dumps(sys.path)],
                pass_fds=[theirs.fileno()],
                start_new_session=True,  # a terminal's Ctrl-C is the coordinator's; the host ends with it
            )
        return _Host(process, Connection(ours.detach()))


def main() -> None:
    """A host's entry point: ``python -m coopt.services.experiment.search_hosts FD SYS_PATH``."""
    fd, path = int(sys.argv[1]), json.loads(sys.argv[2])
    sys.path[:] = path
    from coopt.services.experiment import search_hosts  # by its name, not __main__: what it sends unpickles

    search_hosts._serve(Connection(fd))


if __name__ == "__main__":
    main()
