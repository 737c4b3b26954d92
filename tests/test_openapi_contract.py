"""The OpenAPI document is the contract: schemathesis, with every check, against a live ``coopt serve``.

Every check schemathesis has (server errors, status codes, media types and
bodies against their schemas, schema-valid data accepted and invalid data
refused, auth declared as enforced, ``OPTIONS`` and 405s' ``Allow``, resources
after DELETE), in all its phases, with a fixed seed and a few examples per
operation. Both ways a server is set up: on loopback without a token (auth
optional, and declared so) and with ``COOPT_TOKEN`` (auth required: a change
without it, or with a wrong one, must be a 401). What the checks are told
beyond their defaults is in ``tests/schemathesis.toml``, each with its reason.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from services.runner import open_store
from services.spec import validate
from tests.service_harness import Server, spec

CONFIG = Path(__file__).with_name("schemathesis.toml")


@pytest.mark.parametrize("token", [None, "s3cret"], ids=["no-token", "token"])
def test_the_server_keeps_every_promise_of_its_openapi_document(tmp_path, token):
    data = tmp_path / "data"
    for name in ("kept", "doomed"):  # what a `coopt run` stopped early leaves: incomplete experiments
        open_store(validate(spec(name)), data).close()
    env = {"COOPT_TOKEN": token} if token else None
    server = Server(data, "--workers", "1", "--max-experiments", "1", "--max-seeds", "2",
                    "--max-total-steps", "20000", env=env).start()
    try:
        command = [
            sys.executable, "-m", "schemathesis.cli", "--config-file", str(CONFIG), "--no-color",
            "run", f"{server.url}/openapi.json", "--checks", "all", "--max-examples", "15", "--seed", "1",
            "--generation-database", "none", "--request-timeout", "30",
        ]  # fmt: skip
        if token:
            command += ["--header", f"Authorization: Bearer {token}"]
        done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)  # its cache too
    finally:
        server.stop()
    assert done.returncode == 0, done.stdout[-8000:] + done.stderr[-2000:]
    assert " passed" in done.stdout
    assert not (data / "doomed").exists(), "schemathesis deleted the experiment it was given"
    assert (data / "kept" / "state.sqlite").is_file()
