"""The options each problem, learner, search and early-stop rule takes, read from their params models.

The models (:mod:`coopt.envs.params`) are the one statement of every option: its
type, bounds, default and meaning. This module lists them for the two places a
researcher reads them: the service's OpenAPI document (``openapi.py`` publishes
:func:`models`) and the spec reference, whose tables are this module's output::

    python -m coopt.services.experiment.options docs/spec.md   # rewrite the tables there

``tests/test_docs.py`` fails when the page and the models disagree.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coopt.envs.params import Params, params_model
from coopt.services.experiment.spec import PLUGIN_FIELDS
from coopt.strategies.early_stop import RULES

BEGIN = "<!-- options: written by `python -m coopt.services.experiment.options docs/spec.md` -->"
END = "<!-- /options -->"


@dataclass(frozen=True)
class Configured:
    """One class a spec can name, with its params model."""

    field: str  # problem, learner, search or early_stop
    name: str
    cls: type
    model: type[Params]


def models(known: Mapping[str, Sequence[str]] | None = None) -> Iterator[Configured]:
    """Each named class (``known``: field -> names; default: the built-in ones) that has a model to trust."""
    for field, registry in PLUGIN_FIELDS.items():
        for name in known[field] if known is not None else registry.builtins:
            cls = registry.load(name)
            model = params_model(cls)
            if model is not None:
                yield Configured(field, name, cls, model)


def rule_models() -> Iterator[Configured]:
    """Each early-stop rule with its params model (a strategy's ``early_stop_params``)."""
    for name, rule in RULES.items():
        yield Configured("early_stop", name, rule, rule.Params)


def tables() -> str:
    """The markdown of every built-in class's options, and every early-stop rule's, a table each."""
    parts = [BEGIN]
    for configured in (*models(), *rule_models()):
        rows = [
            f"| `{option}` | {_kind(schema)} | {_default(schema)} | {schema.get('description', '')} |"
            for option, schema in configured.model.model_json_schema()["properties"].items()
        ]
        parts += [
            "",
            f"**{configured.field} `{configured.name}`** - {configured.model.__doc__}",
            "",
            "| option | takes | default | what it is |",
            "|---|---|---|---|",
            *rows,
        ]
    return "\n".join([*parts, "", END])


def _kind(schema: dict[str, Any]) -> str:
    """A property's JSON Schema in words: its type and bounds (``number > 0, <= 1``)."""
    if "anyOf" in schema:
        return " or ".join(_kind(branch) for branch in schema["anyOf"])
    if "enum" in schema:
        return " or ".join(f"`{json.dumps(v)}`" for v in schema["enum"])
    bounds = [
        f"{sign} {schema[key]:g}"
        for key, sign in (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<"))
        if key in schema
    ]
    kind = {"array": "list of designs" if schema.get("items", {}).get("type") == "object" else "list"}.get(
        schema["type"], schema["type"]
    )
    return ", ".join([f"{kind} {bounds[0]}" if bounds else kind, *bounds[1:]])


def _default(schema: dict[str, Any]) -> str:
    return f"`{json.dumps(schema['default'])}`"


def rewrite(page: Path) -> bool:
    """Put the tables between the markers of ``page``; whether it changed."""
    text = page.read_text()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    new = text[:start] + tables() + text[end:]
    page.write_text(new)
    return new != text


if __name__ == "__main__":
    for path in sys.argv[1:]:
        print(f"{path}: {'rewritten' if rewrite(Path(path)) else 'already current'}")
