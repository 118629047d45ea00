"""The server side of the obstacle feed (``/ws/obstacles``): decode, validate, apply frame by frame.

Protocol (JSON text frames):
- client → server: ``{"stamp": s, "obstacles": [...]}`` (the full set) or
  ``{"stamp": s, "upsert": [...], "remove": ["id", ...]}`` (a delta). Obstacles as in ``PUT /obstacles``.
- server → client: exactly one answer per frame: either an ack
  ``{"version": N, "stamp": s, "superseded": k, "stamps": [...]}`` naming the frame's stamp in
  ``stamps`` (one ack may answer several frames applied together: ``stamps`` lists them oldest
  first, ``stamp`` is the newest, ``k = len(stamps) - 1``; ``N`` is the world version that holds
  their effect), or an error ``{"error": kind, "detail": ..., "stamp": s|null}`` for that frame
  alone (the world is unchanged by it; ``null`` when the frame had no readable stamp).

Rejected without closing: binary frames, frames over ``ws_max_frame_bytes``, malformed JSON,
schema errors, invalid obstacles, stamps older than the connection's previous frame. Frames over
the server's hard WebSocket limit (``max_body_bytes``, set on uvicorn) close the connection with
code 1009 (message too big).

Newest frame wins, without an unbounded queue: a reader task decodes and validates each frame as
it arrives and appends it to the connection's pending frames (at most ``MAX_PENDING_FRAMES``;
when full, the reader stops reading, so only this connection's own frames wait); the writer
takes every pending frame at once and applies them with :meth:`World.apply_each`: one version
bump, each frame judged alone against the world the accepted frames before it left. A frame
that is valid against the world it arrives to is therefore never refused because another frame
came with it, and an invalid one is refused alone, with its own stamp. The errors of a batch are
sent before its ack.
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
from server.live.world import WorldSnapshot, WorldUpdate, WorldView, build_obstacles

YIELD_EVERY_S = 0.002  # longest a feed connection's reader runs without letting the event loop go [s]
MAX_PENDING_FRAMES = 64  # decoded frames a feed connection holds before its reader waits for the writer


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


class PendingFrames:
    """The decoded frames not applied yet, oldest first: at most ``limit``; :meth:`put` waits when full."""

    def __init__(self, limit: int = MAX_PENDING_FRAMES) -> None:
        self._frames: list[tuple[WorldUpdate, float]] = []
        self._limit = limit
        self._ready = asyncio.Event()  # frames are pending, or closed
        self._room = asyncio.Event()  # fewer than ``limit`` frames are pending
        self._room.set()
        self._closed = False

    async def put(self, update: WorldUpdate, stamp: float) -> None:
        while len(self._frames) >= self._limit:
            self._room.clear()
            await self._room.wait()
        self._frames.append((update, stamp))
        self._ready.set()

    def close(self) -> None:
        self._closed = True
        self._ready.set()

    async def take(self) -> list[tuple[WorldUpdate, float]] | None:
        """Every pending frame (update, stamp), oldest first; None when closed and nothing is pending."""
        while not self._frames:
            if self._closed:
                return None
            self._ready.clear()
            await self._ready.wait()
        frames, self._frames = self._frames, []
        self._room.set()
        return frames


def answers(
    frames: list[tuple[WorldUpdate, float]],
    snap: WorldSnapshot | None,
    errors: tuple[PlannerError | None, ...],
) -> list[dict]:
    """The replies to ``frames`` applied together (:meth:`World.apply_each`): the errors, then one ack."""
    out = [
        {**error_body(exc), "stamp": stamp}
        for (_, stamp), exc in zip(frames, errors, strict=True)
        if exc is not None
    ]
    applied = [stamp for (_, stamp), exc in zip(frames, errors, strict=True) if exc is None]
    if snap is not None and applied:
        ack = FeedAck(version=snap.version, stamp=applied[-1], superseded=len(applied) - 1, stamps=applied)
        out.append(ack.model_dump())
    return out


async def run_feed(ws: WebSocket, world: WorldView, *, max_frame_bytes: int) -> None:
    """Serve one accepted feed connection until the client leaves."""
    pending = PendingFrames()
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
                await pending.put(update, stamp)
                # With frames already buffered receive() returns without suspending, so a flood
                # would starve the other connections on this loop (/ws/state, HTTP): yield every
                # YIELD_EVERY_S of reading, not after every frame, so that the frames read in
                # between are still applied together.
                if arrived - last_yield > YIELD_EVERY_S:
                    await asyncio.sleep(0)
                    last_yield = time.monotonic()
        finally:
            pending.close()

    reader = asyncio.create_task(read())
    try:
        while (frames := await pending.take()) is not None:
            snap, errors = await world.apply_each_async([update for update, _ in frames])
            for body in answers(frames, snap, errors):
                await send(body)
    except (WebSocketDisconnect, RuntimeError):
        pass  # the client left while we were answering
    finally:
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await reader
