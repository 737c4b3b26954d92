"""A small HTTP client of the coordinator, behind ``coopt submit`` and ``coopt status``.

It speaks only the REST API (httpx), so it needs neither Ray nor the
simulators: a researcher's laptop can submit to a coordinator elsewhere.
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx

from coopt.services.analysis import LOG_NAME
from coopt.services.client.progress import ProgressBar
from coopt.services.server.schemas import TERMINAL_STATES

if TYPE_CHECKING:
    import pandas as pd

DEFAULT_URL = "http://127.0.0.1:8000"


class ClientError(RuntimeError):
    """The coordinator refused a request (its ``detail`` names the field) or could not be reached."""

    def __init__(self, message: str, status_code: int | None = None) -> None:
        super().__init__(message)
        self.status_code = status_code


class CooptClient:
    def __init__(self, url: str = DEFAULT_URL, token: str | None = None, timeout_s: float = 30.0) -> None:
        token = token if token is not None else os.environ.get("COOPT_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.url = url.rstrip("/")
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout_s)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> CooptClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def submit(self, spec: Path | str | Mapping[str, Any]) -> dict[str, Any]:
        """Submit a spec file (YAML or JSON), spec text, or a spec mapping; returns the ``Submitted`` answer."""
        if isinstance(spec, Path):
            text = spec.read_text()
        elif isinstance(spec, Mapping):
            text = json.dumps(dict(spec))  # JSON is YAML
        else:
            text = spec
        return self._request(
            "POST", "/experiments", content=text.encode(), headers={"Content-Type": "application/yaml"}
        )

    def experiments(self) -> list[dict[str, Any]]:
        return self._request("GET", "/experiments")

    def status(self, experiment_id: str) -> dict[str, Any]:
        return self._request("GET", f"/experiments/{experiment_id}")

    def cancel(self, experiment_id: str) -> dict[str, Any]:
        return self._request("POST", f"/experiments/{experiment_id}/cancel")

    def evaluations(self, experiment_id: str) -> pd.DataFrame:
        """The experiment's evaluation log so far, as ``coopt.load`` reads a folder's."""
        import pandas as pd  # only this call needs it

        try:
            response = self._http.get(f"/experiments/{experiment_id}/{LOG_NAME}")
        except httpx.HTTPError as err:
            raise ClientError(f"url: cannot reach {self.url} ({err})") from None
        if response.status_code >= 400:
            raise ClientError(_detail(response), response.status_code)
        return pd.read_parquet(io.BytesIO(response.content))

    def events(self, experiment_id: str) -> Iterator[tuple[str, dict[str, Any]]]:
        """``(kind, data)`` of every event, from the first, until the experiment stops."""
        try:
            with self._http.stream("GET", f"/experiments/{experiment_id}/events", timeout=None) as response:
                if response.status_code >= 400:
                    response.read()
                    raise ClientError(_detail(response), response.status_code)
                kind, data = "message", []
                for line in response.iter_lines():
                    if line.startswith("event:"):
                        kind = line[6:].strip()
                    elif line.startswith("data:"):
                        data.append(line[5:].strip())
                    elif not line and data:
                        yield kind, json.loads("\n".join(data))["data"]
                        kind, data = "message", []
        except httpx.HTTPError as err:
            raise ClientError(f"url: cannot follow {self.url} ({err})") from None

    def wait(self, experiment_id: str, progress: bool = True, reconnect_s: float = 120.0) -> dict[str, Any]:
        """Follow an experiment with a progress bar until it stops; returns its final status.

        A stream that ends early (this client fell behind, or the coordinator
        was restarted: it resumes the experiment) is followed again from its
        first event with a fresh bar; an unreachable coordinator is retried
        for ``reconnect_s`` seconds."""
        lost_since: float | None = None
        while True:
            try:
                status = self.status(experiment_id)
                runs = max(len(status["runs"]), 1)
                bar = ProgressBar(experiment_id, runs, status["steps_total"] // runs, enabled=progress)
                try:
                    for kind, data in self.events(experiment_id):
                        lost_since = None
                        if kind == "status" and data["status"] in TERMINAL_STATES:
                            return self.status(experiment_id)
                        bar.on_event(kind, data)
                finally:
                    bar.close()
            except ClientError as err:
                if err.status_code is not None:  # a refusal, not a lost connection
                    raise
                lost_since = lost_since or time.monotonic()
                if time.monotonic() - lost_since > reconnect_s:
                    raise
                time.sleep(1.0)

    def _request(self, method: str, path: str, **kwargs: Any) -> Any:
        try:
            response = self._http.request(method, path, **kwargs)
        except httpx.HTTPError as err:
            raise ClientError(f"url: cannot reach {self.url} ({err})") from None
        if response.status_code >= 400:
            raise ClientError(_detail(response), response.status_code)
        return response.json()


def _detail(response: httpx.Response) -> str:
    try:
        detail = response.json().get("detail")
    except ValueError:
        detail = None
    return f"{detail or response.text or response.reason_phrase} (HTTP {response.status_code})"
