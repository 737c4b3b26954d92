"""`coopt.Client` against a real `coopt serve`: submit a spec as a dict, follow it, read its log;
a plug-in that breaks the contract is a 422 naming the field, before anything runs (the server
imports the plug-in's module: it is started with --allow-module-plugins)."""

from __future__ import annotations

import pandas as pd
import pytest

import coopt
from coopt.services.experiment.spec import ALLOW_MODULE_PLUGINS
from coopt.services.storage.evaluation_log import TIMING_COLUMNS
from tests.service_harness import TINY, Server

SPEC = {**TINY, "name": "client", "seeds": [1]}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    running = Server(tmp_path_factory.mktemp("client") / "data", "--workers", "1", ALLOW_MODULE_PLUGINS).start()
    yield running
    running.stop()


def test_submit_a_dict_wait_and_read_the_log(server):
    with coopt.Client(server.url) as client:
        assert client.submit(SPEC)["id"] == "client"
        assert client.wait("client", progress=False)["status"] == "finished"
        served = client.evaluations("client")
    on_disk = coopt.load(server.data / "client")
    pd.testing.assert_frame_equal(served.drop(columns=list(TIMING_COLUMNS)), on_disk.drop(columns=list(TIMING_COLUMNS)))
    assert set(served.run_id) == {"single_phase-1-s1", "retrain_every_new_best-0.5-s1"}


def test_a_broken_plug_in_is_refused_at_submission(server):
    with coopt.Client(server.url) as client:
        with pytest.raises(coopt.ClientError) as err:
            client.submit({**SPEC, "name": "broken", "problem": "tests.plugin_cases:NumpyDesign"})
        assert err.value.status_code == 422
        assert str(err.value).startswith(
            "problem: tests.plugin_cases:NumpyDesign.sample_design returned a design that is not JSON"
        )
        with pytest.raises(coopt.ClientError, match="id: "):
            client.status("broken")
