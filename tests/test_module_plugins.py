"""A real `coopt serve` imports a module a client names (``package.module:Class``) only when its operator
started it with ``--allow-module-plugins``; without the flag such a spec is a 422 naming the field and the
flag, refused before the module is imported, and the schema does not offer the pattern."""

from __future__ import annotations

import os
from pathlib import Path

from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, CLASS_PATTERN
from tests.service_harness import Server, rows, spec

PLUGIN = "traced_plugin:Traced"


def traced_plugin(folder: Path) -> tuple[dict[str, str], Path]:
    """A server environment that can import ``traced_plugin:Traced`` (rem2d under a module:Class name),
    and the file each import of it creates."""
    trace = folder / "imported"
    folder.mkdir()
    (folder / "traced_plugin.py").write_text(
        f"from pathlib import Path\nfrom coopt.envs.rem2d.problem import Rem2DProblem\nPath({str(trace)!r}).touch()\n"
        "class Traced(Rem2DProblem):\n    pass\n"
    )
    path = os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path}, trace


def served_problem(server: Server) -> dict:
    return server.http.get("/openapi.json").json()["components"]["schemas"]["ExperimentSpec"]["properties"]["problem"]


def test_without_the_flag_a_module_class_spec_is_refused_and_nothing_is_imported(tmp_path):
    env, trace = traced_plugin(tmp_path / "plugin")
    server = Server(tmp_path / "data", "--workers", "1", env=env).start()
    try:
        for field in ("problem", "learner", "search"):
            response = server.submit(spec(f"by-{field}", **{field: PLUGIN}))
            detail = response.json()["detail"]
            assert response.status_code == 422 and detail.startswith(f"{field}: {PLUGIN} names a module"), detail
            assert ALLOW_MODULE_PLUGINS in detail
            assert not (server.data / f"by-{field}").exists()
        assert served_problem(server)["enum"] == ["evogym", "rem2d", "rem3d", "robogrammar"]
        assert CLASS_PATTERN not in server.http.get("/openapi.json").text
    finally:
        server.stop()
    assert not trace.exists()


def test_with_the_flag_a_module_class_spec_runs(tmp_path):
    env, trace = traced_plugin(tmp_path / "plugin")
    server = Server(tmp_path / "data", "--workers", "1", ALLOW_MODULE_PLUGINS, env=env).start()
    try:
        assert {"type": "string", "pattern": CLASS_PATTERN} in served_problem(server)["anyOf"]
        response = server.submit(spec("traced", problem=PLUGIN, seeds=[1]))
        assert response.status_code == 201, response.text
        server.wait_status("traced", "finished")
        log = rows(server.parquet("traced"))
    finally:
        server.stop()
    assert set(log.problem) == {PLUGIN} and not log.failed.any() and trace.exists()
