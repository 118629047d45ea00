"""The WebSockets against a REAL uvicorn server on a free loopback port, with the `websockets` client."""

from __future__ import annotations

import asyncio
import json
import time
from typing import Any

import httpx
import pytest
import websockets
from server_fixtures import make_app
from websockets.exceptions import ConnectionClosed

from benchmarks.harness import ServerThread, port_is_free

TOKEN = "feed-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def srv():
    app = make_app(token=TOKEN, ws_max_frame_bytes=64 << 10)
    with ServerThread(app, ws_max_size=1 << 20) as s:
        yield s
    assert port_is_free(s.port), "the API port is still bound after shutdown"


def world(srv) -> dict:
    return httpx.get(f"{srv.url}/obstacles").json()


def person(x: float, i: str = "person-1") -> dict:
    return {
        "id": i,
        "kind": "capsule",
        "position": [x, 0.3, 0.8],
        "radius": 0.15,
        "length": 0.9,
        "velocity": [0.2, 0, 0],
    }


def connect(srv, path: str, **kw):
    return websockets.connect(f"{srv.ws_url}{path}", additional_headers=AUTH, open_timeout=5, **kw)


def test_moving_capsule_at_100_hz_is_acknowledged_in_order(srv):
    n, rate = 200, 100.0
    frames: list[dict[str, Any]] = [
        {"stamp": k / rate, "obstacles": [person(0.2 + 0.002 * k)]} for k in range(n)
    ]

    async def run():
        async with connect(srv, "/ws/obstacles") as ws:
            acks = []

            async def receive():
                while True:
                    ack = json.loads(await ws.recv())
                    acks.append(ack)
                    if ack.get("stamp") == frames[-1]["stamp"]:
                        return

            receiver = asyncio.create_task(receive())
            t0 = time.monotonic()
            for k, f in enumerate(frames):
                await ws.send(json.dumps(f))
                await asyncio.sleep(max(0.0, t0 + (k + 1) / rate - time.monotonic()))
            await asyncio.wait_for(receiver, 5.0)
            return acks, time.monotonic() - t0

    before = world(srv)["version"]
    acks, elapsed = asyncio.run(run())
    print(f"{len(acks)} acks for {n} frames in {elapsed:.2f} s")
    assert 1.9 < elapsed < 4.0
    assert all("error" not in a for a in acks), acks
    versions = [a["version"] for a in acks]
    assert versions == sorted(set(versions)) and versions[0] > before
    assert [a["stamp"] for a in acks] == sorted(a["stamp"] for a in acks)
    # No frame is lost: each ack stands for itself plus the frames folded into it.
    assert sum(1 + a["superseded"] for a in acks) == n
    end = world(srv)
    assert end["version"] == versions[-1] and end["stamp"] == frames[-1]["stamp"]
    assert end["obstacles"][0]["position"] == pytest.approx(frames[-1]["obstacles"][0]["position"])


def test_bad_frames_get_errors_and_change_nothing(srv):
    async def run():
        async with connect(srv, "/ws/obstacles") as ws:
            await ws.send(json.dumps({"stamp": 100.0, "obstacles": [person(0.1), person(0.5, "person-2")]}))
            first = json.loads(await ws.recv())
            bad = [
                ("{not json", "MalformedJSON"),
                (b"\x00\x01binary", "BinaryFrame"),
                (
                    json.dumps({"stamp": 101.0, "obstacles": [{**person(0.1), "kind": "cone"}]}),
                    "ValidationError",
                ),
                (
                    json.dumps({"stamp": 101.0, "obstacles": [{**person(0.1), "radius": -1}]}),
                    "ValidationError",
                ),
                (json.dumps({"stamp": 101.0, "obstacles": [], "upsert": []}), "ValidationError"),
                (
                    json.dumps({"stamp": 101.0, "upsert": [person(0.1)], "remove": ["person-1"]}),
                    "ValidationError",
                ),
                (json.dumps({"obstacles": []}), "ValidationError"),
                (
                    json.dumps({"stamp": 101.0, "obstacles": [{**person(0.1), "orientation": [0, 0, 0, 0]}]}),
                    "InvalidObstacle",
                ),
                (json.dumps({"stamp": 99.0, "obstacles": []}), "StaleFrame"),
                (json.dumps({"stamp": 101.0, "obstacles": [], "pad": "x" * (70 << 10)}), "FrameTooLarge"),
            ]
            replies = []
            for frame, _ in bad:
                await ws.send(frame)
                replies.append(json.loads(await ws.recv()))
            return first, replies

    first, replies = asyncio.run(run())
    assert "version" in first
    for (_, kind), reply in zip(
        [
            ("", "MalformedJSON"),
            ("", "BinaryFrame"),
            ("", "ValidationError"),
            ("", "ValidationError"),
            ("", "ValidationError"),
            ("", "ValidationError"),
            ("", "ValidationError"),
            ("", "InvalidObstacle"),
            ("", "StaleFrame"),
            ("", "FrameTooLarge"),
        ],
        replies,
        strict=True,
    ):
        assert reply["error"] == kind, reply
    assert "box, sphere" in replies[2]["detail"] or "'box', 'sphere'" in replies[2]["detail"]
    assert replies[2]["stamp"] == 101.0
    end = world(srv)
    assert end["version"] == first["version"] and [o["id"] for o in end["obstacles"]] == [
        "person-1",
        "person-2",
    ]


def test_deltas_upsert_and_remove(srv):
    async def run():
        async with connect(srv, "/ws/obstacles") as ws:
            await ws.send(json.dumps({"stamp": 200.0, "obstacles": [person(0.1)]}))
            await ws.recv()
            await ws.send(json.dumps({"stamp": 200.1, "upsert": [person(0.4, "person-2")]}))
            await ws.recv()
            await ws.send(
                json.dumps({"stamp": 200.2, "upsert": [person(0.3)], "remove": ["person-2", "ghost"]})
            )
            return json.loads(await ws.recv())

    ack = asyncio.run(run())
    end = world(srv)
    assert end["version"] == ack["version"]
    assert [(o["id"], o["position"][0]) for o in end["obstacles"]] == [("person-1", 0.3)]


def test_frames_over_the_hard_limit_close_the_connection(srv):
    async def run():
        async with connect(srv, "/ws/obstacles", max_size=None) as ws:
            await ws.send(json.dumps({"stamp": 1.0, "obstacles": [], "pad": "x" * (2 << 20)}))
            with pytest.raises(ConnectionClosed) as info:
                await asyncio.wait_for(ws.recv(), 5.0)
            return info.value.rcvd.code if info.value.rcvd else None

    assert asyncio.run(run()) == 1009  # message too big


def test_feed_needs_the_token(srv):
    async def run():
        with pytest.raises(websockets.InvalidStatus) as info:
            async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5):
                pass
        assert info.value.response.status_code == 403
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles?token={TOKEN}", open_timeout=5) as ws:
            await ws.send(json.dumps({"stamp": 1e6, "obstacles": []}))
            return json.loads(await ws.recv())

    assert "version" in asyncio.run(run())


def test_state_streams_at_the_control_rate_and_a_stalled_client_does_not_slow_others(srv):
    async def run():
        async with connect(srv, "/ws/state", close_timeout=0.2) as stalled, connect(srv, "/ws/state") as ws:
            del stalled  # never read: its frames pile up in its own socket only
            t0 = time.monotonic()
            messages = []
            while time.monotonic() - t0 < 1.0:
                messages.append(json.loads(await asyncio.wait_for(ws.recv(), 2.0)))
            return messages

    messages = asyncio.run(run())
    assert len(messages) >= 35, len(messages)  # 50 Hz nominal on a shared 2-core machine
    first = messages[0]
    assert set(first) >= {"seq", "q", "tool_position", "world_version", "task", "path", "timings", "events"}
    assert first["task"]["state"] == "idle" and len(first["q"]) == 6
    assert first["world_version"] == world(srv)["version"]
    assert all("path" not in m for m in messages[1:])  # only when it changes
