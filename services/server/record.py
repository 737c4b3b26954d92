"""What the coordinator holds of one experiment: its spec, status, open store and engine, events and subscribers.

Its own module so that what reads a record (the status, the routes) needs
nothing of the coordinator that writes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from coopt.services.experiment.engine import ExperimentEngine
from coopt.services.experiment.spec import Experiment
from coopt.services.server.events import StreamEvent, Subscription
from coopt.services.storage.store import ExperimentStore


@dataclass
class ExperimentRecord:
    name: str
    folder: Path
    experiment: Experiment
    status: str
    error: str | None = None
    submitted_at: float | None = None
    finished_at: float | None = None
    store: ExperimentStore | None = None  # open while running; the dispatcher thread's once handed over
    engine: ExperimentEngine | None = None
    snapshot: bytes = b""  # ExperimentStatus as JSON
    dirty: bool = False
    rendered_at: float = 0.0
    history: list[StreamEvent] | None = None  # durable events; None until needed for a stopped experiment
    subscribers: set[Subscription] = field(default_factory=set)
