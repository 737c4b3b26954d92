"""The spec reference's option tables are the params models' own words (one source: the models)."""

from __future__ import annotations

from pathlib import Path

from coopt.services.experiment.options import tables

SPEC_PAGE = Path(__file__).parents[1] / "docs" / "spec.md"


def test_the_spec_reference_lists_every_option_as_its_model_states_it():
    assert tables() in SPEC_PAGE.read_text(), (
        "docs/spec.md's option tables differ from the params models: run"
        " `python -m coopt.services.experiment.options docs/spec.md`"
    )
