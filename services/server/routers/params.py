"""What the routers share: the path parameters, the error responses they declare, status JSON handed out as it is."""

from typing import Annotated, Any, Literal

from fastapi import Path as PathParameter
from fastapi import Query, Response

from coopt.services.analysis.figures import FIGURES
from coopt.services.experiment.spec import NAME_PATTERN
from coopt.services.server.schemas import Problem

ExperimentId = Annotated[str, PathParameter(pattern=NAME_PATTERN, description="the experiment's id: its spec's name")]
Figure = Annotated[Literal[FIGURES], PathParameter(description="a figure of the report")]  # type: ignore[valid-type]
RunId = Annotated[str, PathParameter(pattern=r"^[A-Za-z0-9_.+-]+$", description="a run of the experiment (its run_id)")]
DesignId = Annotated[
    int, PathParameter(ge=0, le=2**63 - 1, description="a design of the run (its design_id, in search order)")
]
ImageFormat = Annotated[
    Literal["gif", "png"], PathParameter(description="gif: the design's episode; png: a still of its last frame")
]
DesignPhase = Annotated[
    Literal["search", "retrain"] | None,
    Query(description="the design's row of this phase (default: its quality row, else its last)"),
]


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The refusals a route declares, each a JSON Problem."""
    return {code: {"model": Problem} for code in codes}


def json_bytes(body: bytes) -> Response:
    """Status JSON the coordinator rendered already, handed out as it is."""
    return Response(body, media_type="application/json")
