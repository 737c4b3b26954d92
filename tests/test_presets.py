"""Every shipped spec validates, or names the problem it is still waiting for."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from envs.registry import PROBLEMS
from services.spec import SpecError, load_spec_file

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").rglob("*.yaml"))


def test_the_paper_presets_are_there():
    names = {p.name for p in EXAMPLES}
    for problem in ("evogym", "robogrammar", "rem2d", "rem3d"):
        assert f"{problem}-exp1.yaml" in names
        assert f"quick-{problem}.yaml" in names or problem not in PROBLEMS


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: str(p.relative_to(p.parents[1])))
def test_example_specs_validate(path):
    problem = yaml.safe_load(path.read_text())["problem"]
    if problem in PROBLEMS:
        experiment = load_spec_file(path)
        assert experiment.runs
    else:
        with pytest.raises(SpecError, match=f"problem: unknown problem '{problem}'"):
            load_spec_file(path)


def test_paper_presets_use_the_studys_budget():
    for path in EXAMPLES:
        if path.parent.name == "paper":
            spec = yaml.safe_load(path.read_text())
            assert spec["total_steps"] == 8_000_000 and spec["seeds"] == 60
