"""The OpenAPI document is the contract: schemathesis, with every check, against a live ``coopt serve``.

Every check schemathesis has (server errors, status codes, media types and
bodies against their schemas, schema-valid data accepted and invalid data
refused, auth declared as enforced, ``OPTIONS`` and 405s' ``Allow``, resources
after DELETE), in all its phases (the stateful one follows the links from a
submission to its experiment's routes), with a fixed seed and a few examples
per operation. Both ways a server is set up: on loopback without a token (auth
optional, and declared so) and the built-in plug-ins only, and with
``COOPT_TOKEN`` (auth required: a change without it, or with a wrong one, must
be a 401) and ``--allow-module-plugins`` (the schema then offers
``package.module:Class``). What the checks are told beyond their defaults is in
``tests/schemathesis.toml``, each with its reason: a schema-valid spec may be
refused only by the rules named there (``tests/schemathesis_hooks.py`` holds
every 422 to them), those no JSON Schema can state.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from coopt.services.experiment.runner import open_store
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS, validate
from tests.service_harness import Server, spec

CONFIG = Path(__file__).with_name("schemathesis.toml")
HOOKS = Path(__file__).with_name("schemathesis_hooks.py")


@pytest.mark.parametrize(
    "token, flags", [(None, ()), ("s3cret", (ALLOW_MODULE_PLUGINS,))], ids=["no-token", "token-module-plugins"]
)
def test_the_server_keeps_every_promise_of_its_openapi_document(tmp_path, token, flags):
    data = tmp_path / "data"
    open_store(validate(spec("left")), data).close()  # what a `coopt run` stopped early leaves: incomplete
    env = {"COOPT_TOKEN": token} if token else None
    server = Server(
        data,
        "--workers",
        "1",
        "--max-experiments",
        "1",
        "--max-seeds",
        "2",
        "--max-total-steps",
        "20000",
        *flags,
        env=env,
    ).start()
    try:
        command = [
            sys.executable, "-m", "schemathesis.cli", "--config-file", str(CONFIG), "--no-color",
            "run", f"{server.url}/openapi.json", "--checks", "all", "--max-examples", "15", "--seed", "1",
            "--generation-database", "none", "--request-timeout", "30",
            # hypothesis' too_slow health check times data generation: on a loaded machine it fails
            # a run that is otherwise right, so it would test the machine's speed, not the contract
            "--suppress-health-check", "too_slow",
        ]  # fmt: skip
        if token:
            command += ["--header", f"Authorization: Bearer {token}"]
        done = subprocess.run(  # in tmp_path: its cache too
            command, cwd=tmp_path, env={**os.environ, "SCHEMATHESIS_HOOKS": str(HOOKS)},
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
    finally:
        server.stop()
    assert done.returncode == 0, done.stdout[-8000:] + done.stderr[-2000:]
    assert " passed" in done.stdout
