"""The OpenAPI document as the contract of one server: its limits, its plug-in names, its auth, its links.

FastAPI's document is taken as the base; what only this server knows is
written into it: the spec's schema with this server's limits on seeds and
total_steps and the plug-in names it takes (``package.module:Class`` only
when started with ``--allow-module-plugins``); auth as a bearer scheme,
optional when the server has no token; every error a JSON
:class:`~coopt.services.server.schemas.Problem`; and links from a
submission's 201 to the routes of the experiment it created.
"""

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from coopt.services.experiment.spec import PLUGIN_FIELDS, ExperimentSpec, PluginPolicy
from coopt.services.server.dependencies import ServerSettings
from coopt.services.server.schemas import Limits


def document(app: FastAPI, settings: ServerSettings) -> dict[str, Any]:
    """``app``'s OpenAPI document, built once."""
    if app.openapi_schema is None:
        schema = get_openapi(title=app.title, version=app.version, summary=app.summary, routes=app.routes)
        spec = ExperimentSpec.model_json_schema(ref_template="#/components/schemas/{model}")
        components = schema.setdefault("components", {})
        schemas = components.setdefault("schemas", {})
        schemas.update(spec.pop("$defs", {}))
        schemas["ExperimentSpec"] = _with_plugins(_with_limits(spec, settings.coordinator.limits), settings.plugins)
        for scheme in components.get("securitySchemes", {}).values():
            scheme["description"] = "COOPT_TOKEN: " + (
                "this server requires it for every change"
                if settings.token
                else "this server has none, so changes need no token"
            )
        for operation in (op for path in schema["paths"].values() for op in path.values()):
            if settings.token is None and "security" in operation:
                operation["security"].append({})  # no token: a change needs no Authorization
            for code, response in operation["responses"].items():
                if int(code) >= 400:  # every refusal is a Problem in JSON, the event stream's too
                    response["content"] = {"application/json": {"schema": {"$ref": "#/components/schemas/Problem"}}}
        _link_submission(schema)
        app.openapi_schema = schema
    return app.openapi_schema


def _with_limits(spec: dict[str, Any], limits: Limits) -> dict[str, Any]:
    """The spec's schema with this server's limits, which admission enforces."""
    properties = spec["properties"]
    properties["total_steps"]["maximum"] = limits.max_total_steps
    count, listed = properties["seeds"]["oneOf"]
    count["maximum"] = listed["maxItems"] = limits.max_seeds
    return spec


def _with_plugins(spec: dict[str, Any], plugins: PluginPolicy) -> dict[str, Any]:
    """The spec's schema naming exactly the plug-ins this server takes, which admission enforces."""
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
