"""What a route needs from the app it runs in: the coordinator, the server's limits and plug-in policy, the token check.

They live on ``app.state`` (set by :func:`~coopt.services.server.app.create_app`), so
the routers are plain module-level ``APIRouter`` objects, as FastAPI's
"Bigger applications" lays them out, and one process could serve two apps.
"""

import hmac
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from fastapi.exceptions import HTTPException
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from coopt.services.experiment.spec import PluginPolicy
from coopt.services.server.coordinator import Coordinator

# The scheme's description (whether this server has a token) is written into the OpenAPI document per app.
bearer = HTTPBearer(auto_error=False, description="COOPT_TOKEN")


@dataclass(frozen=True)
class ServerSettings:
    """What one app was created with: its coordinator, its token (None: changes need none), its plug-in policy."""

    coordinator: Coordinator
    token: str | None
    plugins: PluginPolicy


def settings(request: Request) -> ServerSettings:
    return request.app.state.settings


def coordinator(request: Request) -> Coordinator:
    return settings(request).coordinator


def authorised(request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]) -> None:
    """A change needs ``Authorization: Bearer <COOPT_TOKEN>`` when the server has a token."""
    token = settings(request).token
    if token is None:
        return
    given = credentials.credentials if credentials is not None else ""
    if not hmac.compare_digest(given.encode(), token.encode()):
        raise HTTPException(
            401, "authorization: a valid bearer token (COOPT_TOKEN) is required", {"WWW-Authenticate": "Bearer"}
        )


CoordinatorDep = Annotated[Coordinator, Depends(coordinator)]
SettingsDep = Annotated[ServerSettings, Depends(settings)]
