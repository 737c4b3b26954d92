"""An experiment's results, so far or final: the evaluation log, the report's figures, its summary,
and its designs as ``coopt render`` draws them."""

from pathlib import Path

from fastapi import APIRouter, Response
from fastapi.responses import FileResponse

from coopt.services.analysis import LOG_NAME
from coopt.services.server.dependencies import CoordinatorDep
from coopt.services.server.routers.params import (
    DesignId,
    DesignPhase,
    ExperimentId,
    Figure,
    ImageFormat,
    RunId,
    errors,
)
from coopt.services.server.schemas import Summary

PARQUET = "application/vnd.apache.parquet"

router = APIRouter(prefix="/experiments/{experiment_id}", tags=["results"])


@router.get(
    f"/{LOG_NAME}",  # the log is served under its file's name
    response_class=Response,
    responses={200: {"content": {PARQUET: {}}, "description": "the evaluation log"}, **errors(404, 422)},
)
def evaluations(experiment_id: ExperimentId, coordinator: CoordinatorDep) -> Response:
    """The evaluation log so far (final once the experiment has stopped)."""
    log = coordinator.evaluations(experiment_id)
    filename = f"{experiment_id}-{LOG_NAME}"
    if isinstance(log, Path):
        return FileResponse(log, media_type=PARQUET, filename=filename)
    return Response(log, media_type=PARQUET, headers={"Content-Disposition": f'attachment; filename="{filename}"'})


@router.get(
    "/figures/{figure}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "a figure of the report"}, **errors(404, 409, 422)},
)
def figure(experiment_id: ExperimentId, figure: Figure, coordinator: CoordinatorDep) -> FileResponse:
    """A figure of the study's report, drawn from the rows so far."""
    return FileResponse(coordinator.figure(experiment_id, figure), media_type="image/png")


@router.get(
    "/designs/{run_id}/{design_id}.{format}",
    response_class=Response,
    responses={
        200: {"content": {"image/gif": {}, "image/png": {}}, "description": "the design's episode, or a still"},
        **errors(404, 409, 422),
    },
)
def design(
    experiment_id: ExperimentId,
    run_id: RunId,
    design_id: DesignId,
    format: ImageFormat,
    coordinator: CoordinatorDep,
    phase: DesignPhase = None,
) -> FileResponse:
    """A logged design replayed with its logged controller, as ``coopt render --run RUN --design ID``
    draws it: a GIF of its episode, or a PNG of its last frame; drawn when first asked for, in a
    child process, then kept. 409 when the replay does not score what was logged."""
    path = coordinator.design(experiment_id, run_id, design_id, phase, format)
    return FileResponse(path, media_type=f"image/{format}")


@router.get("/summary", response_model=Summary, responses=errors(404, 409, 422))
def summary(experiment_id: ExperimentId, coordinator: CoordinatorDep) -> Summary:
    """The report's summary (Markdown and its table), from the rows so far."""
    return coordinator.summary(experiment_id)
