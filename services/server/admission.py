"""A submitted spec checked at the door: body size, encoding, JSON or YAML, this server's limits and plug-ins.

Everything is checked before anything is written; each refusal is a
:class:`~coopt.services.server.coordinator.ServiceError` whose detail starts
with the field it is about, in the same words as ``coopt run``'s.
"""

import json
from typing import Any

import yaml
from fastapi import Request
from pydantic import ValidationError

from coopt.services.experiment.spec import (
    Experiment,
    ExperimentSpec,
    PluginPolicy,
    SpecError,
    parse_spec_text,
    validate,
)
from coopt.services.server.errors import ServiceError
from coopt.services.server.schemas import Limits

JSON_TYPES = ("application/json", "text/json")


async def read_body(request: Request, limit: int) -> bytes:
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
        data = parse(text, content_type)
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


def parse(text: str, content_type: str) -> dict[str, Any]:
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
