"""The coordinator's REST API and dashboard (FastAPI; OpenAPI at ``/docs``).

Every route is a thin shell over :class:`~coopt.services.server.coordinator.Coordinator`:
reads hand out what the coordinator already rendered, changes go through its
command queue. The routes are one router per tag (:mod:`.routers`); what a
submission may carry is checked at the door (:mod:`.admission`): the body
size, the spec (the same as ``coopt run``'s, as JSON or YAML), the number of
seeds and ``total_steps``, the plug-in names; each refusal is a 4xx whose
``detail`` starts with the field it is about. When a token is configured
(always when the server listens beyond loopback), every state-changing call
needs ``Authorization: Bearer <COOPT_TOKEN>``.

The OpenAPI document is the contract, and says what this server does
(:mod:`.openapi`); every error is a JSON
:class:`~coopt.services.server.schemas.Problem`; ``OPTIONS`` and every 405
list in ``Allow`` the methods the path has. ``tests/test_openapi_contract.py``
holds the server to it with schemathesis.
"""

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from coopt.envs.params import describe
from coopt.services.experiment.spec import PluginPolicy
from coopt.services.server import openapi
from coopt.services.server.coordinator import Coordinator
from coopt.services.server.dependencies import ServerSettings
from coopt.services.server.errors import ServiceError
from coopt.services.server.routers import experiments, results, service


def create_app(coordinator: Coordinator, token: str | None = None, *, allow_module_plugins: bool = False) -> FastAPI:
    """The API over ``coordinator``, which it starts and stops with the server. Specs may name the
    plug-ins installed now, and ``package.module:Class`` ones only with ``allow_module_plugins``."""
    settings = ServerSettings(coordinator, token, PluginPolicy.installed(allow_module_plugins))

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
        generate_unique_id_function=lambda route: route.name,  # operationIds the links can name
        # FastAPI's OpenTelemetry bridge mistakes the installed opentelemetry's unconfigured logger
        # provider (moved to `opentelemetry.logs`) for a configured one, and so wraps every request
        # in spans and metrics that go nowhere: a quarter of a status request's CPU. The coordinator
        # exports no telemetry.
        telemetry={"tracing": False, "metrics": False, "logs": False},
    )
    app.state.settings = settings
    _handle_errors(app)
    routers = (service.router, experiments.router, results.router)
    app.include_router(service.router)
    app.mount("/static", StaticFiles(directory=service.STATIC), name="static")
    app.include_router(experiments.router)
    app.include_router(results.router)

    @app.options("/{path:path}", include_in_schema=False, status_code=204)
    async def options(request: Request) -> Response:
        return _allow(request, 204)

    # Each path's methods, for Allow: the app's own routes (the docs) and the routers' (FastAPI keeps
    # an included router whole, so the app's route list does not show the routes inside it).
    routes = [*app.router.routes, *(route for router in routers for route in router.routes)]
    app.state.methods = [(route.path_regex, route.methods) for route in routes if getattr(route, "methods", None)]

    app.openapi = lambda: openapi.document(app, settings)  # type: ignore[method-assign]
    return app


def _handle_errors(app: FastAPI) -> None:
    """Every refusal is a JSON Problem whose detail names the field (or the path, or the method)."""

    @app.exception_handler(ServiceError)
    async def service_error(request: Request, error: ServiceError) -> JSONResponse:
        return JSONResponse({"detail": error.detail}, status_code=error.status_code)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, error: RequestValidationError) -> JSONResponse:
        """A bad path or header is a Problem naming it, as a bad spec is (``experiment_id: ...``)."""
        errors = [{**e, "loc": tuple(e["loc"][1:]) or e["loc"]} for e in error.errors()]
        return JSONResponse({"detail": describe(errors)}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, error: StarletteHTTPException) -> Response:
        if error.status_code == 405:
            return _allow(request, 405)
        return await http_exception_handler(request, error)


def _allowed_methods(request: Request) -> set[str]:
    """Every method some route has for this path (Starlette's 405 names only the first route's)."""
    methods: set[str] = set()
    for path, route_methods in request.app.state.methods:
        if path.match(request.scope["path"]):
            methods |= route_methods
    return methods - {"OPTIONS"}


def _allow(request: Request, status_code: int) -> Response:
    """``OPTIONS``' 204 or a 405, each with ``Allow``; a 404 for a path no route has."""
    methods = _allowed_methods(request)
    if not methods:
        return JSONResponse({"detail": f"path: no resource at {request.url.path}"}, status_code=404)
    header: dict[str, Any] = {"Allow": ", ".join(sorted(methods | {"OPTIONS"}))}
    if status_code == 204:
        return Response(status_code=204, headers=header)
    detail = f"method: {request.method} is not allowed here; allowed: {header['Allow']}"
    return JSONResponse({"detail": detail}, status_code=405, headers=header)
