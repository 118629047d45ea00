"""The server side of the obstacle feed (``/ws/obstacles``): decode, validate, coalesce, apply.

Protocol (JSON text frames):
- client → server: ``{"stamp": s, "obstacles": [...]}`` (the full set) or
  ``{"stamp": s, "upsert": [...], "remove": ["id", ...]}`` (a delta). Obstacles as in ``PUT /obstacles``.
- server → client: ``{"version": N, "stamp": s, "superseded": k}`` when an update was applied;
  ``{"error": kind, "detail": ..., "stamp": s|null}`` for a frame that was rejected (the world is
  unchanged by it).

Rejected without closing: binary frames, frames over ``ws_max_frame_bytes``, malformed JSON,
schema errors, invalid obstacles, stamps older than the connection's previous frame. Frames over
the server's hard WebSocket limit (``max_body_bytes``, set on uvicorn) close the connection with
code 1009 (message too big).

Newest frame wins, without a queue: a reader task validates each frame as it arrives and folds
it into a single pending update (:meth:`WorldUpdate.then`: a full set replaces what is pending,
deltas compose, so no upsert or removal is lost); the writer applies whatever is pending. An ack's
``superseded`` counts the older frames folded into it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError
from starlette.websockets import WebSocket, WebSocketDisconnect

from planner import PlannerError
from server.api.schemas import FeedAck, FeedFrame
from server.errors import error_body, summary, validation_errors
from server.live.world import World, WorldUpdate, build_obstacles

YIELD_EVERY_S = 0.002  # longest a feed connection's reader runs without letting the event loop go [s]


class FrameRejected(Exception):
    """A frame that changes nothing; ``body`` is the error reply."""

    def __init__(self, error: str, detail: Any, stamp: float | None = None):
        super().__init__(detail)
        self.body = {"error": error, "detail": detail, "stamp": stamp}


def _stamp_of(data: Any) -> float | None:
    s = data.get("stamp") if isinstance(data, dict) else None
    return float(s) if isinstance(s, int | float) and not isinstance(s, bool) and math.isfinite(s) else None


def decode_frame(
    message: Mapping[str, Any], max_bytes: int, received: float | None = None
) -> tuple[WorldUpdate, float]:
    """Turn one WebSocket message into a validated update and its stamp.

    ``received`` is the monotonic time [s] the message arrived (kept for the decision latency).

    Raises:
        FrameRejected: anything wrong with the frame (the reply says what).
    """
    text = message.get("text")
    if text is None:
        raise FrameRejected("BinaryFrame", "binary frames are not accepted: send JSON text frames")
    size = len(text) if len(text) * 4 <= max_bytes else len(text.encode("utf-8"))
    if size > max_bytes:
        raise FrameRejected("FrameTooLarge", f"frame of {size} bytes; at most {max_bytes} bytes")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise FrameRejected("MalformedJSON", f"frame is not valid JSON: {exc}") from None
    except RecursionError:  # e.g. 50,000 nested brackets: fits the size limit, not the decoder
        raise FrameRejected("MalformedJSON", "frame is not valid JSON: nested too deeply") from None
    stamp = _stamp_of(data)
    try:
        frame = FeedFrame.model_validate(data)
    except ValidationError as exc:
        errors = validation_errors(exc.errors())
        raise FrameRejected("ValidationError", summary(errors), stamp) from None
    try:
        if frame.obstacles is not None:
            update = WorldUpdate(
                full=build_obstacles(o.model_dump() for o in frame.obstacles),
                feed_stamp=frame.stamp,
                received=received,
            )
        else:
            update = WorldUpdate(
                upsert=build_obstacles(o.model_dump() for o in frame.upsert or ()),
                remove=frozenset(frame.remove or ()),
                feed_stamp=frame.stamp,
                received=received,
            )
    except PlannerError as exc:
        raise FrameRejected(type(exc).__name__, str(exc), frame.stamp) from None
    return update, frame.stamp


class PendingUpdate:
    """At most one pending update: a newer frame is folded into it, never queued behind it."""

    def __init__(self) -> None:
        self._update: WorldUpdate | None = None
        self._stamp = 0.0
        self._folded = 0
        self._ready = asyncio.Event()
        self._closed = False

    def put(self, update: WorldUpdate, stamp: float) -> None:
        if self._update is None:
            self._update = update
        else:
            self._update = self._update.then(update)
            self._folded += 1
        self._stamp = stamp
        self._ready.set()

    def close(self) -> None:
        self._closed = True
        self._ready.set()

    async def take(self) -> tuple[WorldUpdate, float, int] | None:
        """The pending update, its newest stamp and how many frames were folded; None when closed."""
        while self._update is None:
            if self._closed:
                return None
            self._ready.clear()
            await self._ready.wait()
        item = (self._update, self._stamp, self._folded)
        self._update, self._folded = None, 0
        return item


async def run_feed(ws: WebSocket, world: World, *, max_frame_bytes: int) -> None:
    """Serve one accepted feed connection until the client leaves."""
    pending = PendingUpdate()
    send_lock = asyncio.Lock()

    async def send(body: dict) -> None:
        async with send_lock:
            await ws.send_text(json.dumps(body))

    async def read() -> None:
        last = -math.inf
        last_yield = time.monotonic()
        try:
            while True:
                message = await ws.receive()
                arrived = time.monotonic()
                if message["type"] == "websocket.disconnect":
                    return
                try:
                    update, stamp = decode_frame(message, max_frame_bytes, arrived)
                    if stamp < last:
                        raise FrameRejected(
                            "StaleFrame", f"stamp {stamp} is older than the previous frame's {last}", stamp
                        )
                except FrameRejected as exc:
                    await send(exc.body)
                    continue
                last = stamp
                pending.put(update, stamp)
                # With frames already buffered receive() returns without suspending, so a flood
                # would starve the other connections on this loop (/ws/state, HTTP): yield every
                # YIELD_EVERY_S of reading, not after every frame, so that the frames read in
                # between are still folded into one update.
                if arrived - last_yield > YIELD_EVERY_S:
                    await asyncio.sleep(0)
                    last_yield = time.monotonic()
        finally:
            pending.close()

    reader = asyncio.create_task(read())
    try:
        while (item := await pending.take()) is not None:
            update, stamp, folded = item
            try:
                snap = world.apply(update)
            except PlannerError as exc:
                await send({**error_body(exc), "stamp": stamp})
                continue
            await send(FeedAck(version=snap.version, stamp=stamp, superseded=folded).model_dump())
    except (WebSocketDisconnect, RuntimeError):
        pass  # the client left while we were answering
    finally:
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await reader
