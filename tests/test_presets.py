"""Every shipped spec validates; a spec naming a plug-in problem (module:Class) validates with its
own folder on the import path, as `coopt run` from that folder imports it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from coopt.envs.rem3d.arena import ARENAS, HEIGHTMAPS_VARIABLE, missing_heightmap
from coopt.services.experiment.spec import load_spec_file

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").rglob("*.yaml"))


def test_the_paper_presets_are_there():
    names = {p.name for p in EXAMPLES}
    for problem in ("evogym", "robogrammar", "rem2d", "rem3d"):
        assert f"{problem}-exp1.yaml" in names
        assert f"quick-{problem}.yaml" in names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: str(p.relative_to(p.parents[1])))
def test_example_specs_validate(path, monkeypatch, tmp_path):
    spec = yaml.safe_load(path.read_text())
    task = (spec.get("problem_params") or {}).get("task", "")
    if spec["problem"] == "rem3d" and missing_heightmap(task):
        # The heightmaps are fetched, not installed (scripts/fetch_gym_rem_heightmaps.py): where they are not
        # here, a made-up one stands in, which validating the spec reads no differently from gym-rem's.
        heights = np.random.default_rng(0).integers(0, 256, size=(32, 32), dtype=np.uint8)
        Image.fromarray(np.stack([heights] * 3, axis=-1)).save(tmp_path / ARENAS[task].heightmap)
        monkeypatch.setenv(HEIGHTMAPS_VARIABLE, str(tmp_path))
    if ":" in spec["problem"]:
        monkeypatch.syspath_prepend(str(path.parent))
    experiment = load_spec_file(path)
    assert experiment.runs


def test_paper_presets_use_the_studys_budget():
    for path in EXAMPLES:
        if path.parent.name == "paper":
            spec = yaml.safe_load(path.read_text())
            assert spec["total_steps"] == 8_000_000 and spec["seeds"] == 60
