"""``/ws/state``: the robot's state streamed at the control rate, one coroutine per client.

A slow client never holds up the others: each connection sends its own frames, always the
newest state (a frame is built when the previous one was sent, so a slow client just gets
fewer frames: nothing queues), and a client that accepts nothing for ``ws_send_timeout_s`` is
closed with code 1008 (event ``client_closed``). A send blocks once the connection's bounded
buffers are full (``ws_send_buffer_bytes``: see ``server.api.ws_protocol``), so such a client holds
at most those buffers, for at most the time to fill them plus the timeout. Clients need not
send anything; whatever they send is ignored.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.schemas import EventPublic, StateMessage, StateTask, TimingsPublic
from server.deps import RuntimeDep, WebSocketGuard
from server.runtime import Runtime

router = APIRouter()
log = logging.getLogger(__name__)


def state_message(rt: Runtime, *, seen_path: int, seen_event: int) -> tuple[StateMessage, bool]:
    """The current state for a client that has seen ``seen_path`` and events up to ``seen_event``.

    Returns the message and whether its ``path`` field is to be sent.
    """
    s = rt.state.snapshot()
    w = rt.world.snapshot()
    goal = s.goal if s.goal is not None else rt.operator.goal
    message = StateMessage(
        seq=s.seq,
        t=s.t,
        q=s.q.tolist(),
        tool_position=s.tool_position.tolist(),
        world_version=w.version,
        feed_age_s=w.feed_age(),
        task=StateTask(
            id=s.task_id,
            state=s.task_state,
            progress=s.progress,
            goal=None if goal is None else goal.tolist(),
            safety_distance_m=rt.operator.safety_distance_m,
        ),
        path_version=s.path_version,
        path=None if s.path is None else s.path.tolist(),
        timings=TimingsPublic(astar_ms=s.astar_ms, omrm_ms=s.omrm_ms, clearance_m=s.clearance_m),
        events=[EventPublic.model_validate(e) for e in s.events if e.id > seen_event],
    )
    return message, s.path_version != seen_path


@router.websocket("/ws/state", dependencies=[WebSocketGuard])
async def state_stream(ws: WebSocket, rt: RuntimeDep) -> None:
    await ws.accept()
    loop = asyncio.get_running_loop()
    period = 1.0 / rt.settings.control_rate_hz
    timeout = rt.settings.ws_send_timeout_s

    async def drain() -> None:  # ends when the client goes away
        while (await ws.receive())["type"] != "websocket.disconnect":
            pass

    watcher = asyncio.create_task(drain())
    seen_path, seen_event = -1, 0
    next_t = loop.time()
    try:
        while not watcher.done():
            message, with_path = state_message(rt, seen_path=seen_path, seen_event=seen_event)
            text = message.model_dump_json(exclude=None if with_path else {"path"})
            try:
                await asyncio.wait_for(ws.send_text(text), timeout)
            except TimeoutError:
                client = f"{ws.client.host}:{ws.client.port}" if ws.client else "?"
                message_text = f"/ws/state client {client} read nothing for {timeout:g} s: closed (1008)"
                log.warning(message_text)
                rt.state.record("client_closed", message_text, {"code": 1008, "client": client})
                # Bounded: a protocol that waits for room before the close frame would wait for ever.
                await asyncio.wait_for(ws.close(code=1008, reason="client too slow"), timeout)
                return
            seen_path = message.path_version
            if message.events:
                seen_event = message.events[-1].id
            next_t += period
            now = loop.time()
            if next_t < now:  # behind (slow client or busy loop): skip ticks, do not burst
                next_t = now
            await asyncio.wait({watcher}, timeout=next_t - now)
    except (WebSocketDisconnect, RuntimeError, OSError, TimeoutError):
        pass
    finally:
        watcher.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await watcher
