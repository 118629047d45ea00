"""uvicorn's WebSocket protocol with bounded per-connection send buffering (:func:`bounded_ws_protocol`).

A client that reads nothing makes the server's sends pile up: in the kernel's socket send buffer
(autotuned up to ``net.ipv4.tcp_wmem``'s max on Linux) and then in the transport's own write
buffer, so without a bound the "closed after ``ws_send_timeout_s`` of blocked sends" rule of
``/ws/state`` would take very long to fire, and each such connection would hold megabytes. Every
WebSocket connection to one of ``bounded_paths`` (``/ws/state``) gets, when it is accepted,

- ``SO_SNDBUF`` = ``send_buffer_bytes`` on the server's side of the socket (Linux doubles it for
  its bookkeeping and stops autotuning it), and
- the transport's write buffer high-water mark at ``send_buffer_bytes`` (uvicorn's ``send``
  waits while the transport is paused above it),

so a send blocks once about ``3 * send_buffer_bytes`` plus the client's receive window are
queued, and the route's timeout then applies. The feed (``/ws/obstacles``) keeps the kernel's
buffers: its acks are written by the loop that applies its frames, and a client slow to read
them must not hold up the world.

Closing such a client: uvicorn's ``send`` waits for room before it writes the close frame, which
never comes. :meth:`BoundedWebSocketProtocol.send` writes the close frame anyway (a few bytes
past the high-water mark) and, if the connection is still open ``ABORT_AFTER_S`` later (the
client still reads nothing, so the closing handshake cannot finish), aborts it: its buffers are
freed.
"""

from __future__ import annotations

import asyncio
import logging
import socket
from typing import Any

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

log = logging.getLogger(__name__)

ABORT_AFTER_S = 10.0  # a close frame not answered by then: abort the connection [s]


def bound_send_buffer(transport: asyncio.BaseTransport, send_buffer_bytes: int) -> None:
    """Set ``SO_SNDBUF`` and the transport's write high-water mark to ``send_buffer_bytes`` [bytes]."""
    sock = transport.get_extra_info("socket")
    if sock is not None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, send_buffer_bytes)
        except OSError as exc:  # e.g. not a TCP socket: the transport's own bound still holds
            log.debug("SO_SNDBUF not set: %s", exc)
    if isinstance(transport, asyncio.WriteTransport):
        transport.set_write_buffer_limits(high=send_buffer_bytes, low=send_buffer_bytes // 4)


class BoundedWebSocketProtocol(WebSocketsSansIOProtocol):
    """:class:`WebSocketsSansIOProtocol` with ``send_buffer_bytes`` of send buffering (module docstring)."""

    send_buffer_bytes: int = 64 << 10
    bounded_paths: frozenset[str] = frozenset({"/ws/state"})

    async def send(self, message: Any) -> None:
        if message.get("type") == "websocket.accept":
            scope = getattr(self, "scope", None) or {}
            if scope.get("path") in self.bounded_paths:
                bound_send_buffer(self.transport, self.send_buffer_bytes)
        blocked_close = (
            message.get("type") == "websocket.close"
            and self.handshake_complete
            and not self.close_sent
            and not self.writable.is_set()
        )
        if blocked_close:
            self.writable.set()  # write the close frame now: there will be no room for it
            self.loop.call_later(ABORT_AFTER_S, self._abort_if_open)
        await super().send(message)

    def _abort_if_open(self) -> None:
        if not self.disconnected:  # open, or closing with buffered bytes nobody reads
            self.transport.abort()


def bounded_ws_protocol(
    send_buffer_bytes: int, paths: frozenset[str] = BoundedWebSocketProtocol.bounded_paths
) -> type[BoundedWebSocketProtocol]:
    """A :class:`BoundedWebSocketProtocol` class for uvicorn's ``ws=`` option, bounding the connections to ``paths``."""
    attrs = {"send_buffer_bytes": int(send_buffer_bytes), "bounded_paths": frozenset(paths)}
    return type("BoundedWebSocketProtocol", (BoundedWebSocketProtocol,), attrs)
