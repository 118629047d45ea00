"""``/ws/state``'s fan-out: one serialised state handed to every reader; a reader that misses frames loses nothing.

Against a real uvicorn server (loopback, free port) with real `websockets` readers, and the
fan-out's own pieces (:mod:`server.api.state_fanout`) for what a dropped frame must not lose.
"""

from __future__ import annotations

import asyncio
import json
from collections import Counter

import pytest
import websockets
from server_fixtures import make_app

from benchmarks.harness import ServerThread
from server.api.schemas import EventPublic, StateMessage, StateTask, TimingsPublic

READERS = 10
FRAMES = 40  # per reader


@pytest.fixture(scope="module")
def srv():
    with ServerThread(make_app()) as s:
        yield s


def test_every_reader_is_handed_the_same_serialised_state(srv):
    """With a feed running (``feed_age_s`` changes every frame), readers that keep up receive
    byte-identical frames: each state was serialised once for all of them."""

    async def run() -> list[list[str]]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as feed:
            stop = asyncio.Event()

            async def send_feed() -> None:
                k = 0
                while not stop.is_set():
                    await feed.send(json.dumps({"stamp": float(k), "obstacles": []}))
                    k += 1
                    await asyncio.sleep(0.02)

            async def drain_feed() -> None:
                async for _ in feed:
                    pass

            jobs = [asyncio.create_task(send_feed()), asyncio.create_task(drain_feed())]
            await asyncio.sleep(0.1)
            readers = [websockets.connect(f"{srv.ws_url}/ws/state", open_timeout=5) for _ in range(READERS)]
            conns = [await r.__aenter__() for r in readers]
            try:

                async def read(ws) -> list[str]:
                    return [await asyncio.wait_for(ws.recv(), 5) for _ in range(FRAMES)]

                texts = await asyncio.gather(*(read(ws) for ws in conns))
            finally:
                for r in readers:
                    await r.__aexit__(None, None, None)
                stop.set()
                for j in jobs:
                    j.cancel()
                await asyncio.gather(*jobs, return_exceptions=True)
            return [list(t) for t in texts]

    texts = asyncio.run(run())
    assert all(json.loads(t[-1])["feed_age_s"] is not None for t in texts)
    seen_by = Counter(text for per_reader in texts for text in set(per_reader[1:]))
    shared = [text for text in set(texts[0][1:]) if seen_by[text] == READERS]
    # Frames are dropped for a reader only when it falls behind; most must be shared by all.
    assert len(shared) >= (FRAMES - 1) // 2, f"{len(shared)} of {FRAMES - 1} frames identical for all readers"


def _message(seq: int, path_version: int, event_ids: list[int]) -> StateMessage:  # one state: path, events
    events = [EventPublic(kind="task", t=float(i), detail=f"event {i}", id=i) for i in event_ids]
    return StateMessage(
        seq=seq,
        t=float(seq),
        q=[0.0] * 6,
        tool_position=[0.0, 0.0, 0.0],
        world_version=0,
        feed_age_s=None,
        task=StateTask(state="idle", goal=None, safety_distance_m=0.1),
        path_version=path_version,
        path=[[0.0, 0.0, float(path_version)]],
        timings=TimingsPublic(),
        events=events,
    )


def test_a_reader_that_misses_frames_gets_the_newest_with_every_unseen_event_and_the_path():
    from server.api.state_fanout import Reader, StateFrame  # here: the server test above runs without it

    async def run() -> None:
        reader = Reader()
        first = StateFrame(_message(1, 1, [1]))
        reader.offer(first)
        got = await reader.next()
        assert got is first
        body = json.loads(got.text_for(-1, 0))
        assert body["path"] == [[0.0, 0.0, 1.0]] and [e["id"] for e in body["events"]] == [1]
        seen_path, seen_event = got.path_version, got.last_event
        # Three frames while the reader was busy: a new path in the second, events 2-4.
        for frame in (
            StateFrame(_message(2, 1, [1, 2])),
            StateFrame(_message(3, 2, [1, 2, 3])),
            StateFrame(_message(4, 2, [2, 3, 4])),
        ):
            reader.offer(frame)
        assert reader.dropped == 2
        newest = await reader.next()
        assert newest is not None and newest.message.seq == 4
        body = json.loads(newest.text_for(seen_path, seen_event))
        assert body["path"] == [[0.0, 0.0, 2.0]]  # the path changed in a dropped frame: sent now
        assert [e["id"] for e in body["events"]] == [2, 3, 4]
        in_sync = json.loads(newest.text_for(2, 3))
        assert "path" not in in_sync and [e["id"] for e in in_sync["events"]] == [4]
        assert newest.text_for(2, 3) is newest.text_for(2, 3)  # serialised once per variant
        reader.close()
        assert await reader.next() is None

    asyncio.run(run())
