"""What answers a request no route serves: the app router's ``default`` (:func:`install`).

A WebSocket handshake to an unknown path is refused with HTTP 404 and the error body, naming the
WebSockets that exist (the ASGI WebSocket denial response, which uvicorn supports). Starlette's own
default closes it, which servers send as 403, the answer to a refused token or Origin. HTTP
requests keep Starlette's 404 (``server.errors`` writes its body).
"""

from __future__ import annotations

from fastapi import FastAPI, WebSocket
from starlette.routing import WebSocketRoute
from starlette.types import ASGIApp, Receive, Scope, Send

from server.api.routes import feed, stream
from server.errors import error_reply

KNOWN = sorted(r.path for m in (feed, stream) for r in m.router.routes if isinstance(r, WebSocketRoute))
DENIAL = "websocket.http.response"  # the ASGI extension that lets a handshake be answered with HTTP


def not_found(fallback: ASGIApp) -> ASGIApp:
    """The router's default: a 404 denial for WebSockets, ``fallback`` (Starlette's) for the rest."""

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "websocket" or DENIAL not in scope.get("extensions", {}):
            await fallback(scope, receive, send)
            return
        detail = f"no WebSocket at {scope['path']}; the WebSockets are {', '.join(KNOWN)}"
        await WebSocket(scope, receive, send).send_denial_response(error_reply(404, "Not Found", detail))

    return app


def install(app: FastAPI) -> None:
    """Answer unmatched requests with :func:`not_found`."""
    app.router.default = not_found(app.router.default)
