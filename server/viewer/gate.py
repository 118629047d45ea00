"""The viewer's gateway: the only way in to viser, which has no Origin check and no authentication.

:class:`GatedViewer` runs viser on an ephemeral loopback port and a :class:`ViewerGate` on the
viewer's own address (``host``, ``port``). The gate, a ``websockets`` asyncio server in its own
thread and event loop:

- answers a plain HTTP GET by fetching the same path from viser's HTTP server (the viewer's
  static client) and returning its status, content headers and body;
- refuses a WebSocket handshake whose ``Origin`` header is present and not allowed with HTTP 403
  (a missing ``Origin``: a client that is not a browser, accepted);
- relays an accepted WebSocket to viser's socket, frame for frame in both directions, with the
  subprotocol the client chose (viser's client offers ``viser-v<version>``) and a per-process
  secret in the ``X-Hybrid-Planner-Gate`` header; when either side closes, the other is closed
  with the same code and reason.

viser's own port is on loopback only, but a local process or a page probing loopback ports could
still open it directly: :class:`GatedViewer` closes (1008) every viser connection whose handshake
lacks the gate's secret, and its widgets act only on events of admitted clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import http
import logging
import secrets
import socket
import threading
from collections.abc import Callable, Collection, Sequence
from typing import Any

from websockets import Headers
from websockets.asyncio.client import ClientConnection, connect
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

from server.viewer.scene import Viewer

log = logging.getLogger(__name__)

GATE_HEADER = "X-Hybrid-Planner-Gate"  # carries ViewerGate.secret on the gate's own viser connections
MAX_FRAME_BYTES = 50 << 20  # a browser's frame to viser (viser's own limit) [bytes]
MAX_PAGE_BYTES = 64 << 20  # a static file fetched from viser [bytes]
UPSTREAM_TIMEOUT_S = 10.0  # to fetch a file from viser or open its socket [s]
PASSED_HEADERS = (
    "content-type",
    "content-length",
    "content-encoding",
    "cache-control",
    "etag",
    "last-modified",
)


def _normalise(origin: str) -> str:
    return origin.strip().lower().rstrip("/")


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 at the time of the call."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _viser_subprotocol(_: ServerConnection, offered: Sequence[Subprotocol]) -> Subprotocol | None:
    return next((p for p in offered if p.startswith("viser-v")), None)


class ViewerGate:
    """Serves (``host``, ``port``) in front of viser's server on 127.0.0.1:``upstream_port``.

    Args:
        host, port: the viewer's address, the one browsers connect to (``port`` busy: another
            port picked by the OS, with a warning; :attr:`port` says which).
        origins: ``origins(port)`` gives the allowed ``Origin`` values (lower case, no trailing
            slash) once the gate's port is known.
    """

    def __init__(self, host: str, port: int, origins: Callable[[int], Collection[str]]):
        self.host, self.requested_port, self._origins_for = host, port, origins
        self.upstream_port = 0
        self.port = port
        self.secret = secrets.token_urlsafe(32)  # sent only to viser, on loopback
        self.allowed: frozenset[str] = frozenset()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._stopping: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # --- life cycle --------------------------------------------------------------------------

    def start(self, upstream_port: int) -> None:
        """Listen on the viewer's address and relay to viser's ``upstream_port``; returns once listening.

        Raises:
            OSError: no port could be bound.
        """
        self.upstream_port = upstream_port
        self._ready.clear()
        self._error = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_until_complete, args=(self._serve(),))
        self._thread.name, self._thread.daemon = "viewer-gate", True
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            self._thread.join()
            self._thread = self._loop = None
            raise self._error

    def stop(self) -> None:
        """Close every connection and the listening socket (the port is free when this returns)."""
        loop, thread, stopping = self._loop, self._thread, self._stopping
        if loop is None or thread is None:
            return
        if stopping is not None:
            loop.call_soon_threadsafe(stopping.set)
        thread.join(timeout=10.0)
        if not thread.is_alive():
            loop.close()
        self._thread = self._loop = self._stopping = None

    async def _listen(self) -> Server:
        options: dict[str, Any] = {
            "process_request": self._process_request,
            "select_subprotocol": _viser_subprotocol,
            "max_size": MAX_FRAME_BYTES,
            "compression": None,
        }
        try:
            return await serve(self._relay, self.host, self.requested_port, **options)
        except OSError:
            if self.requested_port == 0:
                raise
        server = await serve(self._relay, self.host, 0, **options)
        log.warning("viewer port %d busy; the viewer took %d", self.requested_port, _bound_port(server))
        return server

    async def _serve(self) -> None:
        self._stopping = asyncio.Event()
        try:
            server = await self._listen()
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        self.port = _bound_port(server)
        self.allowed = frozenset(_normalise(o) for o in self._origins_for(self.port))
        self._ready.set()
        async with server:
            await self._stopping.wait()

    # --- requests ----------------------------------------------------------------------------

    async def _process_request(self, conn: ServerConnection, request: Request) -> Response | None:
        if request.headers.get("Upgrade", "").lower() != "websocket":
            return await self._fetch(conn, request)
        origins = request.headers.get_all("Origin")
        if not origins or (len(origins) == 1 and _normalise(origins[0]) in self.allowed):
            return None
        origin = ", ".join(origins)
        log.warning("viewer WebSocket refused: origin %r is not allowed", origin[:100])
        return conn.respond(
            http.HTTPStatus.FORBIDDEN,
            f"origin {origin[:100]!r} is not allowed; allowed: {', '.join(sorted(self.allowed))} "
            "(add others to HYBRID_PLANNER_CORS_ORIGINS)\n",
        )

    async def _fetch(self, conn: ServerConnection, request: Request) -> Response:
        """``request``'s path from viser's HTTP server, as a response to send on (502 if viser fails)."""
        try:
            async with asyncio.timeout(UPSTREAM_TIMEOUT_S):
                return await self._get(request)
        except (OSError, TimeoutError, ValueError) as exc:
            log.warning("viewer page %s: viser did not answer: %s", request.path.partition("?")[0], exc)
            return conn.respond(http.HTTPStatus.BAD_GATEWAY, "the viewer is not available\n")

    async def _get(self, request: Request) -> Response:
        reader, writer = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        try:
            lines = [
                f"GET {request.path} HTTP/1.1",
                f"Host: 127.0.0.1:{self.upstream_port}",
                "Connection: close",
            ]
            if "Accept-Encoding" in request.headers:
                lines.append(f"Accept-Encoding: {request.headers['Accept-Encoding']}")
            writer.write(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1"))
            head = await reader.readuntil(b"\r\n\r\n")
            status_line, *header_lines = head.decode("latin-1").split("\r\n")
            _, code, reason = [*status_line.split(" ", 2), ""][:3]
            headers = Headers()
            for line in header_lines:
                name, sep, value = line.partition(":")
                if sep and name.strip().lower() in PASSED_HEADERS:
                    headers[name.strip()] = value.strip()
            length = int(headers.get("Content-Length", "0"))
            if not 0 <= length <= MAX_PAGE_BYTES:
                raise ValueError(f"a body of {length} bytes (at most {MAX_PAGE_BYTES})")
            body = await reader.readexactly(length)
            headers["Connection"] = "close"  # websockets closes the connection after a non-101 answer
            return Response(int(code), reason, headers, body)
        except asyncio.IncompleteReadError as exc:
            raise ValueError(f"viser's answer ended early: {exc}") from None
        finally:
            writer.close()
            with contextlib.suppress(OSError):
                await writer.wait_closed()

    async def _relay(self, downstream: ServerConnection) -> None:
        """Relay ``downstream`` (a browser) to viser's socket until one side closes."""
        sub = downstream.subprotocol
        url = f"ws://127.0.0.1:{self.upstream_port}{downstream.request.path if downstream.request else '/'}"
        try:
            upstream = await connect(
                url,
                subprotocols=[sub] if sub else None,
                max_size=None,
                compression=None,
                proxy=None,
                open_timeout=UPSTREAM_TIMEOUT_S,
                additional_headers={GATE_HEADER: self.secret},
            )
        except (OSError, TimeoutError, InvalidHandshake) as exc:
            log.warning("viewer WebSocket: viser's socket did not open: %s", exc)
            await downstream.close(1011, "the viewer is not available")
            return
        async with upstream:
            await _pump_both(downstream, upstream)


async def _pump(
    source: ServerConnection | ClientConnection, sink: ServerConnection | ClientConnection
) -> None:
    with contextlib.suppress(ConnectionClosed):
        async for message in source:
            await sink.send(message)


async def _pump_both(a: ServerConnection, b: ClientConnection) -> None:
    """Frames from ``a`` to ``b`` and back until one side closes; then close the other likewise."""
    tasks = {asyncio.create_task(_pump(a, b)): (a, b), asyncio.create_task(_pump(b, a)): (b, a)}
    done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    for task in pending:
        task.cancel()
    await asyncio.gather(*pending, return_exceptions=True)
    source, sink = tasks[next(iter(done))]
    code = source.close_code if source.close_code not in (None, 1005, 1006) else 1000
    await sink.close(code, source.close_reason or "")


def _bound_port(server: Server) -> int:
    return int(next(iter(server.sockets)).getsockname()[1])


class GatedViewer(Viewer):
    """A :class:`~server.viewer.scene.Viewer` whose viser is reachable only through a :class:`ViewerGate`.

    viser listens on 127.0.0.1 on a free port; the gate on (``host``, ``port``), which
    :attr:`port` reports. ``origins(port)``: the ``Origin`` values allowed on the viewer's socket.
    Other arguments: as for :class:`Viewer`.
    """

    def __init__(
        self, *args: Any, host: str, port: int, origins: Callable[[int], Collection[str]], **kwargs: Any
    ):
        super().__init__(*args, host="127.0.0.1", port=0, **kwargs)  # viser's port: picked in start()
        self.gate = ViewerGate(host, port, origins)
        self._admitted: set[int] = set()  # viser client ids whose handshake carried the gate's secret

    @property
    def port(self) -> int:
        """The port browsers connect to (the gate's)."""
        return self.gate.port

    def admits(self, event: Any) -> bool:
        """A GUI event acts only when it comes from an admitted client (or from the service itself)."""
        client_id = getattr(event, "client_id", None)
        return client_id is None or client_id in self._admitted

    async def _admit(self, client: Any) -> None:
        """Admit a viser client that came through the gate; close (1008) any other."""
        assert self.server is not None
        connections = getattr(getattr(self.server, "_websock_server", None), "_live_connections", {})
        connection = connections.get(client.client_id)
        supplied = "" if connection is None else connection.request.headers.get(GATE_HEADER, "")
        if supplied and secrets.compare_digest(supplied, self.gate.secret):
            self._admitted.add(client.client_id)
            return
        log.warning("viewer: a viser connection not made through the viewer port was closed")
        if connection is not None:
            await connection.close(1008, "connect through the viewer port")

    def start(self) -> None:
        self.requested_port = free_loopback_port()
        super().start()
        assert self.server is not None
        self.server.on_client_connect(self._admit)
        self.server.on_client_disconnect(lambda client: self._admitted.discard(client.client_id))
        try:
            self.gate.start(self.server.get_port())
        except BaseException:
            super().stop()
            raise

    def stop(self) -> None:
        self.gate.stop()
        super().stop()
