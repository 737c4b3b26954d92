"""Experiments: list, submit, status, cancel, delete, and each one's event stream."""

import asyncio
import json
from collections.abc import AsyncIterable
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.sse import EventSourceResponse, ServerSentEvent

from coopt.services.server.admission import admit, read_body
from coopt.services.server.dependencies import CoordinatorDep, SettingsDep, authorised
from coopt.services.server.routers.params import ExperimentId, errors, json_bytes
from coopt.services.server.schemas import ExperimentStatus, Submitted

router = APIRouter(prefix="/experiments", tags=["experiments"])
guarded = [Depends(authorised)]


@router.get("", response_model=list[ExperimentStatus])
async def experiments(coordinator: CoordinatorDep) -> Response:
    return json_bytes(coordinator.statuses())


@router.post(
    "",
    status_code=201,
    response_model=Submitted,
    dependencies=guarded,
    responses={
        201: {"headers": {"Location": {"description": "the experiment's status", "schema": {"type": "string"}}}},
        **errors(400, 401, 409, 413, 422, 429),
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "description": "the experiment spec, as for `coopt run`",
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/ExperimentSpec"}},
                "application/yaml": {"schema": {"$ref": "#/components/schemas/ExperimentSpec"}},
            },
        }
    },
)
async def submit(request: Request, settings: SettingsDep) -> Response:
    """Submit a spec; the experiment starts at once. The id is the spec's ``name``."""
    coordinator = settings.coordinator
    body = await read_body(request, coordinator.limits.max_body_bytes)
    content_type = request.headers.get("content-type", "")
    experiment = await run_in_threadpool(admit, body, content_type, coordinator.limits, settings.plugins)
    snapshot = await run_in_threadpool(coordinator.submit, experiment)
    status = json.loads(snapshot)
    submitted = Submitted(id=status["id"], status=status["status"], links=status["links"])
    return Response(
        submitted.model_dump_json(),
        status_code=201,
        media_type="application/json",
        headers={"Location": submitted.links.status},
    )


@router.get("/{experiment_id}", response_model=ExperimentStatus, responses=errors(404, 422))
async def experiment(experiment_id: ExperimentId, coordinator: CoordinatorDep) -> Response:
    """Status, and per run the ledger (used / reserved / total, by phase), designs and best fitness."""
    return json_bytes(coordinator.status(experiment_id))


@router.post(
    "/{experiment_id}/cancel",
    response_model=ExperimentStatus,
    dependencies=guarded,
    responses=errors(401, 404, 409, 422, 503),
)
async def cancel(experiment_id: ExperimentId, coordinator: CoordinatorDep) -> Response:
    """Stop dispatching and ask its running tasks to stop; in-flight reservations are released and the log exported."""
    return json_bytes(await run_in_threadpool(coordinator.cancel, experiment_id))


@router.delete(
    "/{experiment_id}",
    status_code=204,
    response_class=Response,
    dependencies=guarded,
    responses=errors(401, 404, 409, 422),
)
async def delete(experiment_id: ExperimentId, coordinator: CoordinatorDep) -> Response:
    """Remove a stopped experiment (finished, cancelled, failed or incomplete) and its folder,
    so that its name can be used again; a running one is a 409 (cancel it first)."""
    await run_in_threadpool(coordinator.delete, experiment_id)
    return Response(status_code=204)


async def subscription(
    experiment_id: ExperimentId, coordinator: CoordinatorDep, last_event_id: Annotated[str | None, Header()] = None
) -> tuple[str, list, Any]:
    loop = asyncio.get_running_loop()
    backlog, live = await run_in_threadpool(coordinator.subscribe, experiment_id, loop, last_event_id)
    return experiment_id, backlog, live


@router.get("/{experiment_id}/events", response_class=EventSourceResponse, responses=errors(404, 422))
async def events(
    subscribed: Annotated[tuple, Depends(subscription)], coordinator: CoordinatorDep
) -> AsyncIterable[ServerSentEvent]:
    """Server-Sent Events, each an ``Event`` (``kind``, ``experiment``, ``data``) named by its kind.

    First every durable event so far (``evaluation``, ``new_best``,
    ``run_finished``), then live ones as they happen, including
    ``task_started``, ``progress`` and ``result``; the stream ends with a
    ``status`` event when the experiment stops. Reconnecting with
    ``Last-Event-ID`` replays only what was missed."""
    experiment_id, backlog, live = subscribed
    try:
        for event in backlog:
            yield ServerSentEvent(event=event.kind, id=event.id, raw_data=event.payload)
            if event.terminal:
                return
        while live is not None:
            event = await live.queue.get()
            if event is None:  # fell too far behind: the client reconnects and is replayed the rest
                return
            yield ServerSentEvent(event=event.kind, id=event.id, raw_data=event.payload)
            if event.terminal:
                return
    finally:
        if live is not None:
            coordinator.unsubscribe(experiment_id, live)
