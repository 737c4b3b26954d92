"""The dashboard's pictures of designs: a logged design replayed by ``coopt render`` in a child
process, once, and served from disk after that.

Which row a request means is ``coopt render --run RUN --design ID [--phase PHASE]``'s: the
design's quality row if it has one, else its last row, or its last row of ``phase``. A design's
rows only ever grow, so the picture of one is still the right one for as long as the design has
the rows it had when it was drawn: a stopped experiment's picture is drawn once (into
``DATA/<name>/renders/``, where ``coopt render`` writes, and again only if it is older than the
exported log), a running one's again only once its design has more rows (into
``DATA/<name>/live/renders/``).

Drawing replays a whole episode with the problem's simulator and learner (seconds, tens of
seconds for a long gym-rem 3D episode): in the coordinator, that would hold the GIL, stalling
dispatch and the API, and leave the simulators' memory behind, so it runs as ``coopt render`` in
a child process, one at a time (a picture asked for twice while it is being drawn is drawn
once), in a thread of the API's pool, never on its event loop.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import threading
from pathlib import Path
from typing import Literal

from coopt.services.analysis import LOG_NAME, RENDERS_FOLDER
from coopt.services.server.errors import ServiceError
from coopt.services.server.record import ExperimentRecord
from coopt.services.server.schemas import TERMINAL_STATES
from coopt.services.storage.store import STORE_NAME, open_read_only

Format = Literal["gif", "png"]
Phase = Literal["search", "retrain"]


class DesignPictures:
    """Every experiment's pictures of designs, drawn when first asked for (see the module docstring)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()  # one drawing at a time; held by a delete while it removes a folder
        self._live: dict[Path, int] = {}  # a running experiment's picture -> its design's rows when drawn

    def picture(
        self, record: ExperimentRecord, run_id: str, design_id: int, phase: Phase | None, format: Format
    ) -> Path:
        """The file showing ``design_id`` of ``run_id``: a GIF of its episode or a PNG of its last frame."""
        runs = [run.run_id for run in record.experiment.runs]
        if run_id not in runs:
            raise ServiceError(
                404, f"run_id: no run {run_id!r} in experiment {record.name!r}; its runs: {', '.join(runs)}"
            )
        try:
            rows = design_rows(record.folder / STORE_NAME, run_id, design_id, phase)
        except sqlite3.OperationalError:  # its folder was deleted since the experiment was looked up
            raise ServiceError(404, f"id: no experiment {record.name!r}") from None
        if not rows:
            of = f" with a {phase} row" if phase is not None else ""
            raise ServiceError(404, f"design_id: no design {design_id}{of} in run {run_id!r}")
        name = f"{run_id}-design{design_id}{'' if phase is None else f'-{phase}'}.{format}"
        exported = record.folder / LOG_NAME
        stopped = record.status in TERMINAL_STATES and exported.is_file()
        path = record.folder / RENDERS_FOLDER / name if stopped else record.folder / "live" / RENDERS_FOLDER / name
        with self.lock:
            if not record.folder.is_dir():  # deleted while this request waited
                raise ServiceError(404, f"id: no experiment {record.name!r}")
            if stopped:
                fresh = path.is_file() and path.stat().st_mtime >= exported.stat().st_mtime
            else:
                fresh = path.is_file() and self._live.get(path) == rows
            if not fresh:
                draw(record.folder, run_id, design_id, phase, path)
                if not stopped:
                    self._live[path] = rows
        return path

    def forget(self, folder: Path) -> None:
        """A deleted experiment's pictures (hold :attr:`lock`)."""
        for path in [p for p in self._live if folder in p.parents]:
            del self._live[path]


def design_rows(store: Path, run_id: str, design_id: int, phase: str | None) -> int:
    """How many rows ``design_id`` of ``run_id`` has committed (of ``phase``, when named)."""
    query = "SELECT COUNT(*) FROM evaluations WHERE run_id = ? AND design_id = ?"
    parameters: tuple = (run_id, design_id)
    if phase is not None:
        query, parameters = query + " AND phase = ?", (*parameters, phase)
    conn = open_read_only(store)
    try:
        return conn.execute(query, parameters).fetchone()[0]
    finally:
        conn.close()


def draw(folder: Path, run_id: str, design_id: int, phase: str | None, path: Path) -> None:
    """``coopt render`` of one design into ``path``, in a child process; a refusal is a 409 with its reason
    (a replay that does not score what was logged says both numbers)."""
    command = [sys.executable, "-m", "coopt.services.cli", "render", str(folder), "--run", run_id]
    command += ["--design", str(design_id), "--out", str(path)]
    if phase is not None:
        command += ["--phase", phase]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines() or [f"exited with {done.returncode}"]
        raise ServiceError(409, f"render: {lines[-1].removeprefix('coopt: error: ')}")
