"""The service itself: the dashboard page, health, and the workers."""

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

from coopt.services.server.dependencies import CoordinatorDep
from coopt.services.server.schemas import Health, WorkerStatus

STATIC = Path(__file__).resolve().parents[1] / "static"

router = APIRouter(tags=["service"])


@router.get("/", include_in_schema=False)
async def dashboard() -> FileResponse:
    return FileResponse(STATIC / "index.html")


@router.get("/healthz", response_model=Health)
async def healthz(coordinator: CoordinatorDep) -> Health:
    return coordinator.health()


@router.get("/workers", response_model=list[WorkerStatus])
async def workers(coordinator: CoordinatorDep) -> list[WorkerStatus]:
    """Each trainer actor: its node, its current task and how busy it has been."""
    return coordinator.workers_status()
