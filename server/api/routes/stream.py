"""``/ws/state``: the robot's state streamed at the control rate to every reader.

One sender task builds and serialises each state once for all readers
(:mod:`server.api.state_fanout`); this route only sends what it is handed. A slow client never
holds up the others: it holds at most one frame, the newest (older ones are dropped, so it just
gets fewer frames: nothing queues), and a client that accepts nothing for ``ws_send_timeout_s``
is closed with code 1008 (event ``client_closed``). A send blocks once the connection's bounded
buffers are full (``ws_send_buffer_bytes``: see ``server.api.ws_protocol``), so such a client holds
at most those buffers, for at most the time to fill them plus the timeout. Clients need not
send anything; whatever they send is ignored.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.state_fanout import fanout_of
from server.deps import RuntimeDep, WebSocketGuard
from server.errors import ServiceError

router = APIRouter()
log = logging.getLogger(__name__)


@router.websocket("/ws/state", dependencies=[WebSocketGuard])
async def state_stream(ws: WebSocket, rt: RuntimeDep) -> None:
    await ws.accept()
    timeout = rt.settings.ws_send_timeout_s
    fanout = fanout_of(ws.app.state, rt)
    reader = fanout.add()

    async def drain() -> None:  # ends when the client goes away
        while (await ws.receive())["type"] != "websocket.disconnect":
            pass

    watcher = asyncio.create_task(drain())
    watcher.add_done_callback(lambda _: reader.close())
    seen_path, seen_event = -1, 0
    try:
        while (frame := await reader.next()) is not None:
            text = frame.text_for(seen_path, seen_event)
            try:
                await asyncio.wait_for(ws.send_text(text), timeout)
            except TimeoutError:
                client = f"{ws.client.host}:{ws.client.port}" if ws.client else "?"
                message_text = f"/ws/state client {client} read nothing for {timeout:g} s: closed (1008)"
                log.warning(message_text)
                with contextlib.suppress(ServiceError):  # a controller process that is gone logs nothing
                    rt.state.record("client_closed", message_text, {"code": 1008, "client": client})
                # Bounded: a protocol that waits for room before the close frame would wait for ever.
                await asyncio.wait_for(ws.close(code=1008, reason="client too slow"), timeout)
                return
            seen_path, seen_event = frame.path_version, max(seen_event, frame.last_event)
    except (WebSocketDisconnect, RuntimeError, OSError, TimeoutError):
        pass
    finally:
        await fanout.remove(reader)
        watcher.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await watcher
