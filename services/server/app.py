"""The coordinator's REST API and dashboard (FastAPI; OpenAPI at ``/docs``).

Every route is a thin shell over :class:`~coopt.services.server.coordinator.Coordinator`:
reads hand out what the coordinator already rendered, changes go through its
command queue. What a request may carry is checked here, at the door: the
body size, the spec (the same as ``coopt run``'s, as JSON or YAML), the
number of seeds and ``total_steps``; each refusal is a 4xx whose ``detail``
starts with the field it is about. When a token is configured (always when
the server listens beyond loopback), every state-changing call needs
``Authorization: Bearer <COOPT_TOKEN>``.

The OpenAPI document is the contract, and says what this server does: the
spec's schema is its model's, with this server's limits on seeds and
total_steps and the plug-in names it takes (``package.module:Class`` only
when started with ``--allow-module-plugins``); a submission's 201 links to
the routes of the experiment it created; auth is a bearer scheme, optional
when the server has no token; every error is a JSON
:class:`~coopt.services.server.schemas.Problem`; ``OPTIONS`` and every 405 list in
``Allow`` the methods the path has. ``tests/test_openapi_contract.py`` holds
the server to it with schemathesis.
"""

# No `from __future__ import annotations`: FastAPI reads the routes' annotations, which
# name dependencies local to create_app.
import asyncio
import hmac
import json
from collections.abc import AsyncIterable, AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from fastapi import Depends, FastAPI, Header, Request, Response
from fastapi import Path as PathParameter
from fastapi.concurrency import run_in_threadpool
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import HTTPException, RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.sse import EventSourceResponse, ServerSentEvent
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from coopt.services.server.coordinator import Coordinator, ServiceError
from coopt.services.server.schemas import ExperimentStatus, Health, Limits, Problem, Submitted, Summary, WorkerStatus
from coopt.services.experiment.spec import (
    NAME_PATTERN,
    PLUGIN_FIELDS,
    Experiment,
    ExperimentSpec,
    PluginPolicy,
    SpecError,
    describe,
    parse_spec_text,
    validate,
)
from coopt.services.server.status import FIGURES

STATIC = Path(__file__).parent / "static"
PARQUET = "application/vnd.apache.parquet"
JSON_TYPES = ("application/json", "text/json")


ExperimentId = Annotated[str, PathParameter(pattern=NAME_PATTERN, description="the experiment's id: its spec's name")]
Figure = Annotated[Literal[FIGURES], PathParameter(description="a figure of the report")]  # type: ignore[valid-type]


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {code: {"model": Problem} for code in codes}


def create_app(coordinator: Coordinator, token: str | None = None, *, allow_module_plugins: bool = False) -> FastAPI:
    """The API over ``coordinator``, which it starts and stops with the server. Specs may name the
    plug-ins installed now, and ``package.module:Class`` ones only with ``allow_module_plugins``."""
    limits = coordinator.limits
    plugins = PluginPolicy.installed(allow_module_plugins)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await run_in_threadpool(coordinator.start)
        yield
        await run_in_threadpool(coordinator.stop)

    app = FastAPI(
        title="coopt coordinator",
        summary="Co-optimise robot design and control under a fixed budget of simulation steps.",
        version="0.1.0",
        lifespan=lifespan,
        generate_unique_id_function=lambda route: route.name,  # operationIds the links below can name
        # FastAPI's OpenTelemetry bridge mistakes the installed opentelemetry's unconfigured logger
        # provider (moved to `opentelemetry.logs`) for a configured one, and so wraps every request
        # in spans and metrics that go nowhere: a quarter of a status request's CPU. The coordinator
        # exports no telemetry.
        telemetry={"tracing": False, "metrics": False, "logs": False},
    )
    bearer = HTTPBearer(
        auto_error=False,
        description="COOPT_TOKEN: "
        + ("this server requires it for every change" if token else "this server has none, so changes need no token"),
    )

    def authorised(credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]) -> None:
        if token is None:
            return
        given = credentials.credentials if credentials is not None else ""
        if not hmac.compare_digest(given.encode(), token.encode()):
            raise HTTPException(
                401, "authorization: a valid bearer token (COOPT_TOKEN) is required", {"WWW-Authenticate": "Bearer"}
            )

    @app.exception_handler(ServiceError)
    async def service_error(request: Request, error: ServiceError) -> JSONResponse:
        return JSONResponse({"detail": error.detail}, status_code=error.status_code)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, error: RequestValidationError) -> JSONResponse:
        """A bad path or header is a Problem naming it, as a bad spec is (``experiment_id: ...``)."""
        errors = [{**e, "loc": tuple(e["loc"][1:]) or e["loc"]} for e in error.errors()]
        return JSONResponse({"detail": describe(errors)}, status_code=422)

    def allowed_methods(request: Request) -> set[str]:
        """Every method some route has for this path (Starlette's 405 names only the first route's)."""
        methods: set[str] = set()
        for route in app.router.routes:
            if getattr(route, "methods", None) and route.matches(request.scope)[0] is not Match.NONE:
                methods |= route.methods  # type: ignore[attr-defined]
        return methods - {"OPTIONS"}

    def allow(request: Request, status_code: int) -> Response:
        methods = allowed_methods(request)
        if not methods:
            return JSONResponse({"detail": f"path: no resource at {request.url.path}"}, status_code=404)
        header = {"Allow": ", ".join(sorted(methods | {"OPTIONS"}))}
        if status_code == 204:
            return Response(status_code=204, headers=header)
        detail = f"method: {request.method} is not allowed here; allowed: {header['Allow']}"
        return JSONResponse({"detail": detail}, status_code=405, headers=header)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, error: StarletteHTTPException) -> Response:
        if error.status_code == 405:
            return allow(request, 405)
        return await http_exception_handler(request, error)

    def json_bytes(body: bytes) -> Response:
        """Status JSON the coordinator rendered already, handed out as it is."""
        return Response(body, media_type="application/json")

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/healthz", response_model=Health, tags=["service"])
    async def healthz() -> Health:
        return coordinator.health()

    @app.get("/workers", response_model=list[WorkerStatus], tags=["service"])
    async def workers() -> list[WorkerStatus]:
        """Each trainer actor: its node, its current task and how busy it has been."""
        return coordinator.workers_status()

    @app.get("/experiments", response_model=list[ExperimentStatus], tags=["experiments"])
    async def experiments() -> Response:
        return json_bytes(coordinator.statuses())

    @app.post(
        "/experiments",
        status_code=201,
        response_model=Submitted,
        tags=["experiments"],
        dependencies=[Depends(authorised)],
        responses={
            201: {"headers": {"Location": {"description": "the experiment's status", "schema": {"type": "string"}}}},
            **_errors(400, 401, 409, 413, 422, 429),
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
    async def submit(request: Request) -> Response:
        """Submit a spec; the experiment starts at once. The id is the spec's ``name``."""
        body = await _read_body(request, limits.max_body_bytes)
        experiment = await run_in_threadpool(admit, body, request.headers.get("content-type", ""), limits, plugins)
        snapshot = await run_in_threadpool(coordinator.submit, experiment)
        status = json.loads(snapshot)
        submitted = Submitted(id=status["id"], status=status["status"], links=status["links"])
        return Response(
            submitted.model_dump_json(),
            status_code=201,
            media_type="application/json",
            headers={"Location": submitted.links.status},
        )

    @app.get(
        "/experiments/{experiment_id}",
        response_model=ExperimentStatus,
        tags=["experiments"],
        responses=_errors(404, 422),
    )
    async def experiment(experiment_id: ExperimentId) -> Response:
        """Status, and per run the ledger (used / reserved / total, by phase), designs and best fitness."""
        return json_bytes(coordinator.status(experiment_id))

    @app.post(
        "/experiments/{experiment_id}/cancel",
        response_model=ExperimentStatus,
        tags=["experiments"],
        dependencies=[Depends(authorised)],
        responses=_errors(401, 404, 409, 422, 503),
    )
    async def cancel(experiment_id: ExperimentId) -> Response:
        """Stop dispatching and ask its running tasks to stop; in-flight reservations are released and the log exported."""
        return json_bytes(await run_in_threadpool(coordinator.cancel, experiment_id))

    @app.delete(
        "/experiments/{experiment_id}",
        status_code=204,
        response_class=Response,
        tags=["experiments"],
        dependencies=[Depends(authorised)],
        responses=_errors(401, 404, 409, 422),
    )
    async def delete(experiment_id: ExperimentId) -> Response:
        """Remove a stopped experiment (finished, cancelled, failed or incomplete) and its folder,
        so that its name can be used again; a running one is a 409 (cancel it first)."""
        await run_in_threadpool(coordinator.delete, experiment_id)
        return Response(status_code=204)

    async def subscription(
        experiment_id: ExperimentId, last_event_id: Annotated[str | None, Header()] = None
    ) -> tuple[str, list, Any]:
        loop = asyncio.get_running_loop()
        backlog, live = await run_in_threadpool(coordinator.subscribe, experiment_id, loop, last_event_id)
        return experiment_id, backlog, live

    @app.get(
        "/experiments/{experiment_id}/events",
        response_class=EventSourceResponse,
        tags=["experiments"],
        responses=_errors(404, 422),
    )
    async def events(subscribed: Annotated[tuple, Depends(subscription)]) -> AsyncIterable[ServerSentEvent]:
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

    @app.get(
        "/experiments/{experiment_id}/evaluations.parquet",
        tags=["results"],
        response_class=Response,
        responses={200: {"content": {PARQUET: {}}, "description": "the evaluation log"}, **_errors(404, 422)},
    )
    def evaluations(experiment_id: ExperimentId) -> Response:
        """The evaluation log so far (final once the experiment has stopped)."""
        log = coordinator.evaluations(experiment_id)
        filename = f"{experiment_id}-evaluations.parquet"
        if isinstance(log, Path):
            return FileResponse(log, media_type=PARQUET, filename=filename)
        return Response(log, media_type=PARQUET, headers={"Content-Disposition": f'attachment; filename="{filename}"'})

    @app.get(
        "/experiments/{experiment_id}/figures/{figure}.png",
        tags=["results"],
        response_class=Response,
        responses={200: {"content": {"image/png": {}}, "description": "a figure of the report"}, **_errors(404, 409, 422)},
    )
    def figure(experiment_id: ExperimentId, figure: Figure) -> FileResponse:
        """A figure of the study's report, drawn from the rows so far."""
        return FileResponse(coordinator.figure(experiment_id, figure), media_type="image/png")

    @app.get(
        "/experiments/{experiment_id}/summary",
        response_model=Summary,
        tags=["results"],
        responses=_errors(404, 409, 422),
    )
    def summary(experiment_id: ExperimentId) -> Summary:
        """The report's summary (Markdown and its table), from the rows so far."""
        return coordinator.summary(experiment_id)

    @app.options("/{path:path}", include_in_schema=False, status_code=204)
    async def options(request: Request) -> Response:
        return allow(request, 204)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, summary=app.summary, routes=app.routes)
            spec = ExperimentSpec.model_json_schema(ref_template="#/components/schemas/{model}")
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            components.update(spec.pop("$defs", {}))
            components["ExperimentSpec"] = _with_plugins(_with_limits(spec, limits), plugins)
            for operation in (op for path in schema["paths"].values() for op in path.values()):
                if token is None and "security" in operation:
                    operation["security"].append({})  # no token: a change needs no Authorization
                for code, response in operation["responses"].items():
                    if int(code) >= 400:  # every refusal is a Problem in JSON, the event stream's too
                        response["content"] = {"application/json": {"schema": {"$ref": "#/components/schemas/Problem"}}}
            _link_submission(schema)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


def _with_limits(spec: dict[str, Any], limits: Limits) -> dict[str, Any]:
    """The spec's schema with this server's limits, which :func:`admit` enforces."""
    properties = spec["properties"]
    properties["total_steps"]["maximum"] = limits.max_total_steps
    count, listed = properties["seeds"]["oneOf"]
    count["maximum"] = listed["maxItems"] = limits.max_seeds
    return spec


def _with_plugins(spec: dict[str, Any], plugins: PluginPolicy) -> dict[str, Any]:
    """The spec's schema naming exactly the plug-ins this server takes, which :func:`admit` enforces."""
    properties = spec["properties"]
    for field in PLUGIN_FIELDS:
        properties[field] = plugins.schema(field, properties[field])
    return spec


def _link_submission(schema: dict[str, Any]) -> None:
    """Links from a submission's 201 to every operation on the experiment it created, so a client
    (and schemathesis' stateful phase) knows the returned ``id`` is their ``experiment_id``."""
    operations = [
        operation["operationId"]
        for path, methods in schema["paths"].items()
        if path.startswith("/experiments/{experiment_id}")
        for operation in methods.values()
    ]
    created = schema["paths"]["/experiments"]["post"]["responses"]["201"]
    created["links"] = {
        operation: {"operationId": operation, "parameters": {"experiment_id": "$response.body#/id"}}
        for operation in operations
    }


async def _read_body(request: Request, limit: int) -> bytes:
    too_big = ServiceError(413, f"body: larger than this server's limit of {limit} bytes")
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise too_big
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise too_big
        chunks.append(chunk)
    return b"".join(chunks)


def admit(body: bytes, content_type: str, limits: Limits, plugins: PluginPolicy) -> Experiment:
    """Parse and check a submitted spec completely, before anything is written, and its plug-in
    names against this server's before any is resolved (resolving may import a module)."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise ServiceError(400, "spec: the body is not UTF-8 text") from None
    try:
        data = _parse(text, content_type)
        spec = _model(data)
        seeds = spec.seeds if isinstance(spec.seeds, int) else len(spec.seeds)
        if seeds > limits.max_seeds:
            raise ServiceError(422, f"seeds: {seeds} seeds, over this server's limit of {limits.max_seeds}")
        if spec.total_steps > limits.max_total_steps:
            raise ServiceError(
                422, f"total_steps: {spec.total_steps}, over this server's limit of {limits.max_total_steps}"
            )
        plugins.check(spec)
        return validate(spec)
    except SpecError as err:
        raise ServiceError(422, str(err)) from None


def _parse(text: str, content_type: str) -> dict[str, Any]:
    if content_type.split(";")[0].strip().lower() in JSON_TYPES:
        try:
            data = json.loads(text)
        except (ValueError, RecursionError) as err:
            raise SpecError(f"spec: not valid JSON ({err})") from None
        if not isinstance(data, dict):
            raise SpecError("spec: must be a mapping of fields")
        return data
    if _has_aliases(text):  # aliases can nest into an exponentially large document
        raise SpecError("spec: YAML anchors and aliases are not accepted")
    try:
        return parse_spec_text(text)
    except RecursionError:
        raise SpecError("spec: nested too deeply") from None


def _has_aliases(text: str) -> bool:
    try:
        return any(isinstance(event, yaml.AliasEvent) for event in yaml.parse(text, Loader=yaml.SafeLoader))
    except yaml.YAMLError:
        return False  # parse_spec_text says what is wrong with it


def _model(data: dict[str, Any]) -> ExperimentSpec:
    """The spec's fields, checked, without resolving it yet (so limits are checked first)."""
    try:
        return ExperimentSpec.model_validate(data)
    except ValidationError:
        validate(data)  # fails the same way, and words the error as `coopt run` does, naming the field
        raise
