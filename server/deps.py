"""FastAPI dependencies: the runtime's parts as ``Annotated`` aliases, and the token check.

Routes ask for what they use (``robot: RobotDep``), so tests can swap any part with
``app.dependency_overrides`` or by passing ``robot=`` / ``database=`` to ``create_app``.
The dependencies are ``async def`` on purpose: they only look things up, and FastAPI would run
each plain ``def`` dependency in its thread pool (a thread hop apiece on every request).
"""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, WebSocketException, status
from starlette.requests import HTTPConnection

from planner import RobotModel
from server.live.control import ControlLoop
from server.live.replay import ScenarioReplay
from server.live.tasks import TaskManager
from server.live.world import World
from server.runtime import Runtime
from server.settings import Settings


async def get_runtime(conn: HTTPConnection) -> Runtime:
    runtime = getattr(conn.app.state, "runtime", None)
    if runtime is None:
        raise RuntimeError("the app's lifespan has not run (use `with TestClient(app) as client:`)")
    return runtime


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]


async def get_settings(rt: RuntimeDep) -> Settings:
    return rt.settings


async def get_robot(rt: RuntimeDep) -> RobotModel:
    return rt.robot


async def get_tasks(rt: RuntimeDep) -> TaskManager:
    return rt.tasks


async def get_replay(rt: RuntimeDep) -> ScenarioReplay:
    return rt.replay


async def get_control(rt: RuntimeDep) -> ControlLoop:
    return rt.control


async def get_world(rt: RuntimeDep) -> World:
    return rt.world


SettingsDep = Annotated[Settings, Depends(get_settings)]
RobotDep = Annotated[RobotModel, Depends(get_robot)]
TasksDep = Annotated[TaskManager, Depends(get_tasks)]
ReplayDep = Annotated[ScenarioReplay, Depends(get_replay)]
ControlDep = Annotated[ControlLoop, Depends(get_control)]
WorldDep = Annotated[World, Depends(get_world)]


async def require_token(conn: HTTPConnection, settings: SettingsDep) -> None:
    """Check ``Authorization: Bearer <token>`` (WebSockets may send ``?token=`` instead).

    A no-op when no token is configured (allowed only on a loopback bind: see
    ``Settings.check_exposure``). HTTP answers 401; a WebSocket handshake is refused with
    close code 1008 (policy violation), which servers send as HTTP 403.
    """
    expected = settings.token_value
    if not expected:
        return
    scheme, _, value = conn.headers.get("authorization", "").partition(" ")
    supplied = value.strip() if scheme.lower() == "bearer" else ""
    websocket = conn.scope["type"] == "websocket"
    if not supplied and websocket:
        supplied = conn.query_params.get("token", "")
    if supplied and secrets.compare_digest(supplied.encode(), expected.encode()):
        return
    reason = "missing or wrong token: send 'Authorization: Bearer <token>'" + (
        " or ?token=" if websocket else ""
    )
    if websocket:
        raise WebSocketException(code=status.WS_1008_POLICY_VIOLATION, reason=reason)
    raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail=reason, headers={"WWW-Authenticate": "Bearer"})


Authorized = Depends(require_token)
