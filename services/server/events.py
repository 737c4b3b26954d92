"""Server-Sent Events of the coordinator: what a committed row tells the stream, and one
subscriber's queue, filled from the dispatcher thread and drained on the client's event loop."""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Any

from coopt.strategies.budget import configuration_label, on_quality_curve, quality_phase

SUBSCRIBER_BACKLOG = 10_000  # events a slow SSE client may lag behind before its stream is ended
# What an evaluation event carries of a row (the big JSON columns stay in the Parquet).
EVENT_COLUMNS = [
    "run_id",
    "task_id",
    "strategy",
    "budget_per_design",
    "seed",
    "phase",
    "rung",
    "rung_budget",
    "design_id",
    "complexity",
    "quantity",
    "length",
    "steps",
    "steps_total",
    "total_steps",
    "fitness",
    "best_fitness",
    "is_new_best",
    "failed",
    "stopped_early",
]


@dataclass(frozen=True)
class StreamEvent:
    """An event ready for the wire: its SSE id (durable events only), name and JSON payload."""

    id: str | None
    kind: str
    payload: str

    @property
    def terminal(self) -> bool:
        return self.kind == "status"


class Subscription:
    """One SSE client: events are pushed from any thread onto the client's event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop, backlog: int = SUBSCRIBER_BACKLOG) -> None:
        self.loop = loop
        self.queue: asyncio.Queue[StreamEvent | None] = asyncio.Queue(backlog)
        self.closed = False

    def push(self, event: StreamEvent) -> None:
        try:
            self.loop.call_soon_threadsafe(self._deliver, event)
        except RuntimeError:  # the client's loop is gone: the server is shutting down
            self.closed = True

    def _deliver(self, event: StreamEvent) -> None:
        if self.closed:
            return
        if self.queue.full():
            # A client this far behind gets its stream ended rather than unbounded memory;
            # it reconnects with Last-Event-ID and is replayed what it missed.
            while not self.queue.empty():
                self.queue.get_nowait()
            self.queue.put_nowait(None)
            self.closed = True
            return
        self.queue.put_nowait(event)


def row_events(row: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """A committed row as the stream tells it: an evaluation, and a new best when it is one
    on the run's quality curve."""
    data = finite_values({c: row[c] for c in EVENT_COLUMNS})
    data["configuration"] = configuration_label(row["strategy"], row["budget_per_design"])
    data["quality"] = on_quality_curve(quality_phase(row["strategy"]), row["phase"], row["rung_budget"])
    events = [("evaluation", data)]
    if data["quality"] and row["is_new_best"]:
        events.append(("new_best", data))
    return events


def finite_values(data: dict[str, Any]) -> dict[str, Any]:
    """JSON has no NaN or infinity: such a value is sent as null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in data.items()}
