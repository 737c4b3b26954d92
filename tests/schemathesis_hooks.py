"""A check of our own for tests/test_openapi_contract.py, loaded by schemathesis (``SCHEMATHESIS_HOOKS``).

``positive_data_acceptance`` lets ``POST /experiments`` answer a schema-valid spec with 422
(``tests/schemathesis.toml``), because some rules of a spec are beyond any JSON Schema. That
alone would let any refusal through, so this check holds every such 422 to the rules
named in the toml: a refusal whose ``detail`` matches none of them is a rule the schema
should have stated, and fails the run.
"""

from __future__ import annotations

import re
from typing import Any

import schemathesis


@schemathesis.check
class RefusedOnlyByNamedRules:
    """A schema-valid request refused with 422 only by a rule the toml names (``rules``: name -> regex of the detail)."""

    def __init__(self, rules: dict[str, str]) -> None:
        self.rules = {name: re.compile(pattern) for name, pattern in rules.items()}

    def after_response(self, ctx: Any, response: Any, case: Any) -> None:
        if case.meta is None or not case.meta.generation.mode.is_positive or response.status_code != 422:
            return
        detail = response.json()["detail"]
        if not any(rule.match(detail) for rule in self.rules.values()):
            raise AssertionError(
                f"a schema-valid spec was refused by a rule tests/schemathesis.toml does not name: {detail}"
            )
