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

from coopt.envs.base import Problem
from coopt.envs.registry import PROBLEMS
from coopt.services.experiment.options import models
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
        spec = _with_plugins(_with_limits(spec, settings.coordinator.limits), settings.plugins)
        schemas["ExperimentSpec"] = _with_params(spec, schemas, settings.plugins)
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


def _with_params(spec: dict[str, Any], schemas: dict[str, Any], plugins: PluginPolicy) -> dict[str, Any]:
    """The spec's schema tying each ``<kind>_params`` to the model of the class it configures.

    Every known problem, learner and search with a :class:`~coopt.envs.params.Params` model is
    published as ``<kind>_params.<name>`` (a problem's with its budget knobs, ``quantity`` and
    ``length``, beside), and the spec's ``allOf`` says which applies: the one named, or, for the
    learner and the search, the problem's default when the spec names none.
    """
    rules: list[dict[str, Any]] = []
    for configured in models(plugins.known):
        field, name = configured.field, configured.name
        component = f"{field}_params.{name}"
        published = configured.model.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas.update(published.pop("$defs", {}))
        if field == "problem":
            published["properties"].update(_knobs(configured.cls))
        schemas[component] = published
        named = {"properties": {field: {"const": name}}, "required": [field]}
        by_default = [  # a learner or search left out is the problem's default
            {"properties": {"problem": {"const": problem}, field: {"type": "null"}}}
            for problem in (plugins.known["problem"] if field != "problem" else ())
            if getattr(PROBLEMS.load(problem), f"default_{field}") == name
        ]
        # One rule per class (not one per way to name it): generators that explore a schema's
        # branches, schemathesis' among them, give up on the product of many more.
        rules.append(
            {
                "if": {"anyOf": [named, *by_default]} if by_default else named,
                "then": {"properties": {f"{field}_params": {"$ref": f"#/components/schemas/{component}"}}},
            }
        )
    spec["allOf"] = [*spec.get("allOf", []), *rules]
    return spec


def _knobs(problem: type[Problem]) -> dict[str, Any]:
    """The budget knobs a spec sets in ``problem_params`` beside the constructor's params."""
    return {
        "quantity": {
            "type": "integer",
            "minimum": 1,
            "default": problem.default_quantity,
            "description": f"{problem.quantity_unit} per design at budget_per_design 1",
        },
        "length": {
            "type": "integer",
            "minimum": 1,
            "default": problem.default_length,
            "description": f"the length knob, in steps ({problem.step_unit})",
        },
    }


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
