"""FastAPI dependencies: the runtime's parts as ``Annotated`` aliases; the token and WebSocket Origin checks.

Also what the token check needs around it: :class:`SelectSubprotocol` (the ASGI middleware
that answers a browser offering its token as a subprotocol) and :class:`RedactTokens` (no
token in a log line).

Routes ask for what they use (``robot: RobotDep``), so tests can swap any part with
``app.dependency_overrides`` or by passing ``robot=`` / ``database=`` to ``create_app``.
The dependencies are ``async def`` on purpose: they only look things up, and FastAPI would run
each plain ``def`` dependency in its thread pool (a thread hop apiece on every request).
"""

from __future__ import annotations

import logging
import re
import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, WebSocket, WebSocketException, status
from starlette.requests import HTTPConnection
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from planner import RobotModel
from server.controller.remote import RemoteControl, RemoteReplay, RemoteTasks, RemoteWorld
from server.live.control import ControlLoop
from server.live.replay import ScenarioReplay
from server.live.tasks import TaskManager
from server.live.world import World
from server.runtime import Runtime
from server.settings import Settings

log = logging.getLogger(__name__)

SUBPROTOCOL = "hybrid-planner"
"""The subprotocol a WebSocket client offers beside ``bearer.<token>``; the server selects it."""
BEARER_SUBPROTOCOL = "bearer."
_SECRET = re.compile(r"(token=|bearer\.)[^\s&\"',;]+", re.IGNORECASE)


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


async def get_tasks(rt: RuntimeDep) -> TaskManager | RemoteTasks:
    return rt.tasks


async def get_replay(rt: RuntimeDep) -> ScenarioReplay | RemoteReplay:
    return rt.replay


async def get_control(rt: RuntimeDep) -> ControlLoop | RemoteControl:
    return rt.control


async def get_world(rt: RuntimeDep) -> World | RemoteWorld:
    return rt.world


SettingsDep = Annotated[Settings, Depends(get_settings)]
RobotDep = Annotated[RobotModel, Depends(get_robot)]
TasksDep = Annotated[TaskManager | RemoteTasks, Depends(get_tasks)]
ReplayDep = Annotated[ScenarioReplay | RemoteReplay, Depends(get_replay)]
ControlDep = Annotated[ControlLoop | RemoteControl, Depends(get_control)]
WorldDep = Annotated[World | RemoteWorld, Depends(get_world)]


def _supplied_token(conn: HTTPConnection) -> str:
    """The token a request carries: ``Authorization: Bearer``; a WebSocket also a ``bearer.`` subprotocol or ``?token=``."""
    scheme, _, value = conn.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    if conn.scope["type"] != "websocket":
        return ""
    for offered in conn.scope.get("subprotocols", ()):
        if offered.startswith(BEARER_SUBPROTOCOL):
            return offered.removeprefix(BEARER_SUBPROTOCOL)
    return conn.query_params.get("token", "")


async def require_token(conn: HTTPConnection, settings: SettingsDep) -> None:
    """Check the token (``Authorization: Bearer <token>``; WebSockets: also a subprotocol or ``?token=``).

    A WebSocket may offer the subprotocol ``bearer.<token>`` (what a browser can send; offer
    :data:`SUBPROTOCOL` beside it, which the server then selects: see :class:`SelectSubprotocol`)
    or send ``?token=`` (redacted from the log: :class:`RedactTokens`). A no-op when no token is
    configured (allowed only on a loopback bind: see ``Settings.check_exposure``). HTTP answers
    401; a WebSocket handshake is refused with close code 1008 (policy violation), which servers
    send as HTTP 403.
    """
    expected = settings.token_value
    if not expected:
        return
    supplied = _supplied_token(conn)
    if supplied and secrets.compare_digest(supplied.encode(), expected.encode()):
        return
    websocket = conn.scope["type"] == "websocket"
    reason = "missing or wrong token: send 'Authorization: Bearer <token>'" + (
        f", the subprotocol '{BEARER_SUBPROTOCOL}<token>' or ?token=" if websocket else ""
    )
    if websocket:
        raise WebSocketException(code=status.WS_1008_POLICY_VIOLATION, reason=reason)
    raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail=reason, headers={"WWW-Authenticate": "Bearer"})


Authorized = Depends(require_token)


def listener_port(scope: Scope, settings: Settings) -> int:
    """The port the connection came in on (``settings.port`` when the server does not say)."""
    server = scope.get("server")
    return int(server[1]) if server and server[1] is not None else settings.port


async def check_origin(ws: WebSocket, settings: SettingsDep) -> None:
    """Refuse (close 1008: HTTP 403) a handshake whose ``Origin`` is present and not allowed.

    Allowed: ``settings.websocket_origins`` of the port the connection came in on (the
    service's own origins and ``cors_origins``). No ``Origin``: a client that is not a
    browser (the feed client, motion capture), allowed.
    """
    origins = ws.headers.getlist("origin")
    if settings.origin_allowed(origins, listener_port(ws.scope, settings)):
        return
    log.warning("WebSocket %s refused: origin %r is not allowed", ws.url.path, ", ".join(origins)[:100])
    raise WebSocketException(
        code=status.WS_1008_POLICY_VIOLATION,
        reason="origin not allowed: add it to HYBRID_PLANNER_CORS_ORIGINS",
    )


async def guard_websocket(ws: WebSocket, settings: SettingsDep) -> None:
    """Every WebSocket route's handshake check: the ``Origin`` (:func:`check_origin`), then the token."""
    await check_origin(ws, settings)
    await require_token(ws, settings)


WebSocketGuard = Depends(guard_websocket)


class SelectSubprotocol:
    """ASGI middleware: a WebSocket that offered :data:`SUBPROTOCOL` is accepted with it.

    Browsers fail a handshake whose answer names no subprotocol when they offered some, so a
    browser that sends its token as a ``bearer.<token>`` subprotocol also offers
    :data:`SUBPROTOCOL`, and every route's ``accept()`` answers with that one.
    """

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "websocket" or SUBPROTOCOL not in scope.get("subprotocols", ()):
            await self.app(scope, receive, send)
            return

        async def send_selected(message: Message) -> None:
            if message["type"] == "websocket.accept" and not message.get("subprotocol"):
                message = {**message, "subprotocol": SUBPROTOCOL}
            await send(message)

        await self.app(scope, receive, send_selected)


class RedactTokens(logging.Filter):
    """Rewrites a record's message with every ``token=<value>`` and ``bearer.<value>`` as ``…=***``."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        redacted = _SECRET.sub(r"\1***", message)
        if redacted != message:
            record.msg, record.args = redacted, None
        return True


def redact_tokens_in_logs() -> None:
    """Add :class:`RedactTokens` to every handler of the root and uvicorn's loggers (once each)."""
    for name in (None, "uvicorn", "uvicorn.error", "uvicorn.access"):
        for handler in logging.getLogger(name).handlers:
            if not any(isinstance(f, RedactTokens) for f in handler.filters):
                handler.addFilter(RedactTokens())
