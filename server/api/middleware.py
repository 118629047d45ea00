"""ASGI middleware: a request body size limit (HTTP only; WebSocket frames are limited by the server),
and the ``Origin`` check of every HTTP request that may change something."""

from __future__ import annotations

import json

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.deps import listener_port
from server.settings import Settings

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


async def _reply_json(send: Send, status: int, error: str, detail: str) -> None:
    body = json.dumps({"error": error, "detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class OriginCheck:
    """Answer 403 to a request other than GET/HEAD/OPTIONS whose ``Origin`` is present and not allowed.

    The same rule as the WebSocket handshakes (``Settings.origin_allowed``): a page of another
    site cannot make the operator's browser start a task, replay or change the world, whatever
    content type it sends (CORS alone stops only the requests that need a preflight).
    """

    def __init__(self, app: ASGIApp, settings: Settings):
        self.app, self.settings = app, settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            origins = [v.decode("latin-1") for k, v in scope["headers"] if k == b"origin"]
            if not self.settings.origin_allowed(origins, listener_port(scope, self.settings)):
                detail = "origin not allowed: add it to HYBRID_PLANNER_CORS_ORIGINS"
                await _reply_json(send, 403, "ForbiddenOrigin", detail)
                return
        await self.app(scope, receive, send)


class BodySizeLimit:
    """Answer 413 to bodies over ``max_bytes``, announced (Content-Length) or streamed (chunked)."""

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    def _too_large(self) -> HTTPException:
        return HTTPException(413, detail=f"request body larger than {self.max_bytes} bytes")

    async def _reply_413(self, send: Send) -> None:
        await _reply_json(send, 413, "PayloadTooLarge", str(self._too_large().detail))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            await self._reply_413(send)
            return
        seen = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise self._too_large()  # FastAPI re-raises HTTPException from body reading
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except HTTPException as exc:
            if exc.status_code != 413 or started:
                raise
            await self._reply_413(send)
