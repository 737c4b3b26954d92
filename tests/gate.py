"""Hold a run at a moment of the test's choosing: episodes that wait on a gate the test opens.

A test that needs something to happen *inside* a run (a node joining, a kill,
a cancel, a signal) must not race the run: on a fast machine the run ends
before the event, on a slow one the event comes too late. So the run's
episodes take tickets: every episode of a gated problem takes the next ticket
number (across every worker process and node of this machine, in the order
episodes begin) and waits until the test has let that many through. With the
gate shut at N, the run cannot end - some training waits at its next
episode - and the test does its deed at a moment it chose; then it opens the
gate and the run finishes exactly as an ungated run would (the gate only
delays episodes, it changes no number).

The gate is a folder (shared by the test and the workers, on one machine):
``allowed`` holds how many tickets may pass (``open``: all), ``issued`` how
many were taken, and ``holders`` one line per ticket: number, Ray node id and
pid of the worker that took it. ``lock`` serialises the lot (``flock``).

Problems: ``tests.gate:GatedRem2D`` (gym-rem 2D, ``problem_params: {gate: DIR}``) and
``tests.gate:GatedRoboGrammar`` (RoboGrammar: a training takes its ticket as MPPI builds
its model); :func:`gated` turns a gym-rem 2D or RoboGrammar spec into one whose episodes pass a gate.
"""

from __future__ import annotations

import fcntl
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopt.envs.base import Design, EpisodeResult
from coopt.envs.rem2d.problem import Rem2DProblem
from coopt.envs.robogrammar.problem import RoboGrammarProblem
from coopt.envs.robogrammar.simulation import RolloutModel

POLL_S = 0.01


@dataclass(frozen=True)
class Ticket:
    number: int
    node_id: str
    pid: int


class Gate:
    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    # ---- the worker's side -----------------------------------------------------

    def enter(self) -> int:
        """Take the next ticket and wait until it may pass; its number."""
        with self._locked():
            number = self.issued()
            self._write("issued", str(number + 1))
            with open(self.folder / "holders", "a") as holders:
                holders.write(f"{number} {_node_id()} {os.getpid()}\n")
        while number >= self.allowed():
            time.sleep(POLL_S)
        return number

    # ---- the test's side -------------------------------------------------------

    def issued(self) -> int:
        path = self.folder / "issued"
        return int(path.read_text()) if path.exists() else 0

    def allowed(self) -> float:
        path = self.folder / "allowed"
        if not path.exists():
            return 0
        text = path.read_text()
        return math.inf if text == "open" else int(text)

    def let_through(self, count: int) -> None:
        """``count`` more tickets may pass."""
        with self._locked():
            allowed = self.allowed()
            if allowed != math.inf:
                self._write("allowed", str(int(allowed) + count))

    def open(self) -> None:
        """Every ticket passes, now and from now on."""
        with self._locked():
            self._write("allowed", "open")

    def waiting(self) -> list[Ticket]:
        """The tickets taken and not yet let through: the episodes the gate holds now."""
        allowed = self.allowed()
        return [t for t in self.holders() if t.number >= allowed]

    def holders(self) -> list[Ticket]:
        path = self.folder / "holders"
        if not path.exists():
            return []
        with self._locked():  # no half-written line
            text = path.read_text()
        tickets = []
        for line in text.splitlines():
            number, node_id, pid = line.split(" ")
            tickets.append(Ticket(int(number), node_id, int(pid)))
        return tickets

    def hold_until(
        self, reached: Callable[[], Any], *, step: int, limit: int, alive: Callable[[], bool], timeout_s: float = 600
    ) -> Any:
        """Let ``step`` tickets through at a time, each time the gate holds an episode again, until
        ``reached()`` is true; then the gate holds the run there (at least one episode waits).
        With ``step=0`` the run stays held while the test waits for ``reached()``.

        ``limit`` caps the tickets let through: keep it below the run's episodes,
        so the run cannot end. ``alive()`` is false once the run ended (a failure:
        the run did not wait for the gate). ``timeout_s`` only bounds a broken run.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            held = bool(self.waiting())
            value = reached()
            if value and held:
                return value
            assert alive(), "the run ended while the gate held it: is its problem gated?"
            assert time.monotonic() < deadline, f"timed out: {self.issued()} tickets taken, {self.allowed()} allowed"
            if held and not value:
                assert self.allowed() + step <= limit, f"more than {limit} tickets let through"
                self.let_through(step)
            time.sleep(POLL_S * 5)

    def _write(self, name: str, text: str) -> None:
        """Replace a file whole, so a reader without the lock never sees it half written."""
        part = self.folder / f"{name}.part"
        part.write_text(text)
        os.replace(part, self.folder / name)

    @contextmanager
    def _locked(self) -> Iterator[None]:
        with open(self.folder / "lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)


def _node_id() -> str:
    """The Ray node this process runs on ("" outside Ray)."""
    import ray

    return ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""


def gated(spec: dict[str, Any], gate: Gate) -> dict[str, Any]:
    """A gym-rem 2D or RoboGrammar ``spec`` whose episodes pass ``gate`` (everything else, and so every row, the same)."""
    problems = {"rem2d": "tests.gate:GatedRem2D", "robogrammar": "tests.gate:GatedRoboGrammar"}
    assert spec["problem"] in problems, spec["problem"]
    return {
        **spec,
        "problem": problems[spec["problem"]],
        "problem_params": {**spec.get("problem_params", {}), "gate": str(gate.folder)},
    }


def episodes(spec: dict[str, Any]) -> int:
    """About how many episodes a gym-rem 2D spec's runs take (the problem charges length + 1 steps
    per episode): a gate that lets through half as many holds the runs before they can end."""
    runs = len(spec["strategies"]) * (spec["seeds"] if isinstance(spec["seeds"], int) else len(spec["seeds"]))
    return runs * spec["total_steps"] // (spec["problem_params"]["length"] + 1)


class GatedRem2D(Rem2DProblem):
    """gym-rem 2D whose every episode first passes ``gate`` (a folder; see :class:`Gate`)."""

    def __init__(self, *, gate: str, **params: Any) -> None:
        super().__init__(**params)
        self.gate = Gate(gate)

    def episode(self, design: Design, params: np.ndarray, length: int, seed: int) -> EpisodeResult:
        self.gate.enter()
        return super().episode(design, params, length, seed)


class GatedRoboGrammar(RoboGrammarProblem):
    """RoboGrammar whose every training (MPPI asks for the design's model once) first passes ``gate``."""

    def __init__(self, *, gate: str, **params: Any) -> None:
        super().__init__(**params)
        self.gate = Gate(gate)

    def rollout_model(self, design: Design) -> RolloutModel:
        self.gate.enter()
        return super().rollout_model(design)
