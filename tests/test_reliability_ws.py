"""WebSocket abuse against a real uvicorn on a free loopback port.

Promises: whatever a client sends (malformed JSON, binary frames, frames over 64 KiB, a flood of
20,000 frames, connections that never read or vanish mid-frame), the server answers with an error
reply or a documented close code (1009: over the hard limit; 1008: a /ws/state client that reads
nothing, within its bounded send buffers' fill time plus ``ws_send_timeout_s``),
other clients and the control loop keep going (its tick count advances at the control rate, read
from GET /stats), no acknowledged world update is lost, and memory stays bounded (VmRSS of this
process, which runs the server in a thread).
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import websockets
from server_fixtures import make_app
from websockets.exceptions import ConnectionClosed

from benchmarks.harness import ServerThread

FLOOD_FRAMES = 20_000
FLOOD_BUDGET_S = 30.0
MAX_RSS_GROWTH_MB = 64.0


def rss_mb() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.fixture(scope="module")
def srv() -> Iterator[ServerThread]:
    app = make_app(ws_max_frame_bytes=64 << 10)
    with ServerThread(app, ws_max_size=1 << 20, timeout=60) as s:
        yield s


def ticks(srv: ServerThread) -> int:
    return int(httpx.get(f"{srv.url}/stats", timeout=10).json()["ticks"])


def sphere(x: float, i: str = "s") -> dict[str, Any]:
    return {"id": i, "kind": "sphere", "position": [x, -0.6, 0.9], "radius": 0.05}


def test_bad_frames_get_an_error_reply_and_the_connection_stays_open(srv: ServerThread) -> None:
    before = httpx.get(f"{srv.url}/obstacles").json()

    async def run() -> list[dict[str, Any]]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", max_size=None) as ws:
            replies = []
            for frame in (
                "{not json",
                b"\x00\x01binary",
                json.dumps({"stamp": 1.0, "obstacles": [sphere(0.1)], "pad": "x" * (70 << 10)}),
                json.dumps({"stamp": 1.0, "obstacles": [{"kind": "blob"}]}),
                "[" * 100_000,  # over 64 KiB: FrameTooLarge
                "[" * 50_000,  # under it, too deep for the JSON decoder
                '{"stamp": 1.0, "obstacles": [' + '{"a":' * 10_000 + "1" + "}" * 10_000 + "]}",
                json.dumps({"stamp": float("nan"), "obstacles": []}),
            ):
                await ws.send(frame)
                replies.append(json.loads(await asyncio.wait_for(ws.recv(), 5)))
            await ws.send(json.dumps({"stamp": 2.0, "obstacles": []}))  # still served
            replies.append(json.loads(await asyncio.wait_for(ws.recv(), 5)))
            return replies

    replies = asyncio.run(run())
    kinds = [r.get("error") for r in replies[:-1]]
    assert kinds[:3] == ["MalformedJSON", "BinaryFrame", "FrameTooLarge"], replies
    assert kinds[4:7] == ["FrameTooLarge", "MalformedJSON", "MalformedJSON"], replies
    assert all(k is not None for k in kinds), replies
    assert "version" in replies[-1], replies[-1]
    after = httpx.get(f"{srv.url}/obstacles").json()
    assert after["obstacles"] == before["obstacles"]


def test_a_frame_over_the_hard_limit_closes_with_1009(srv: ServerThread) -> None:
    async def run() -> int | None:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", max_size=None) as ws:
            await ws.send("x" * (2 << 20))
            try:
                await asyncio.wait_for(ws.recv(), 5)
            except ConnectionClosed as exc:
                return exc.rcvd.code if exc.rcvd else None
        return None

    assert asyncio.run(run()) == 1009
    assert httpx.get(f"{srv.url}/health").status_code == 200


def test_a_flood_loses_no_update_and_the_control_loop_keeps_ticking(srv: ServerThread) -> None:
    """20,000 frames as fast as the client can send them, while another client reads /ws/state."""
    rss0, ticks0, t0 = rss_mb(), ticks(srv), time.monotonic()

    state_count = [0]
    done = threading.Event()

    def watch_state() -> None:  # its own thread and event loop: the flood must not starve it client-side
        async def watch() -> None:
            async with websockets.connect(f"{srv.ws_url}/ws/state") as ws:
                while not done.is_set():
                    await asyncio.wait_for(ws.recv(), 5)
                    state_count[0] += 1

        asyncio.run(watch())

    watcher = threading.Thread(target=watch_state)
    watcher.start()
    time.sleep(0.2)

    async def run() -> tuple[int, int, int, float]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles") as ws:
            acked = superseded = errors = 0
            last_stamp = -1.0

            async def receive() -> None:
                nonlocal acked, superseded, errors, last_stamp
                async for message in ws:
                    body = json.loads(message)
                    if "version" in body:
                        acked += 1
                        superseded += body["superseded"]
                        last_stamp = body["stamp"]
                    else:
                        errors += 1
                    if acked + superseded + errors >= sent:
                        return

            sent = FLOOD_FRAMES
            reader = asyncio.create_task(receive())
            deadline = time.monotonic() + FLOOD_BUDGET_S
            for k in range(FLOOD_FRAMES):
                frame = {"stamp": float(k), "upsert": [sphere(0.001 * (k % 500), f"s{k % 8}")]}
                await ws.send(json.dumps(frame))
                if k % 64 == 0:
                    await asyncio.sleep(0)  # let this client read its acks
                if time.monotonic() > deadline:
                    sent = k + 1
                    break
            await asyncio.wait_for(reader, 20)
        return sent, acked + superseded, errors, time.monotonic() - t0

    sent, covered, errors, elapsed = asyncio.run(run())
    done.set()
    watcher.join(timeout=10)
    state_frames = state_count[0]
    rate = sent / elapsed
    print(f"flood: {sent} frames in {elapsed:.1f} s ({rate:.0f}/s), {state_frames} /ws/state frames")
    assert errors == 0 and covered == sent  # every frame acknowledged, folded or applied
    world = httpx.get(f"{srv.url}/obstacles").json()
    # Newest wins and deltas compose: every id's last upsert is the one in the world.
    expected = {f"s{k % 8}": 0.001 * (k % 500) for k in range(sent)}
    assert {
        o["id"]: o["position"][0] for o in world["obstacles"] if o["id"].startswith("s")
    } == pytest.approx(expected)
    rate_hz = httpx.get(f"{srv.url}/stats").json()["rate_hz"]
    assert ticks(srv) - ticks0 >= 0.5 * rate_hz * elapsed, "the control loop stalled during the flood"
    assert state_frames >= 0.3 * rate_hz * elapsed, "/ws/state starved during the flood"
    assert httpx.get(f"{srv.url}/health", timeout=5).status_code == 200
    assert rss_mb() - rss0 < MAX_RSS_GROWTH_MB


def _handshake(port: int, path: str, rcvbuf: int | None = None) -> socket.socket:
    s = socket.socket()
    if rcvbuf is not None:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.settimeout(5)
    s.connect(("127.0.0.1", port))
    key = "dGhlIHNhbXBsZSBub25jZQ=="
    s.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def _abort(s: socket.socket) -> None:
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST, no close frame
    s.close()


def test_never_reading_and_vanishing_clients_do_not_hurt_the_others(srv: ServerThread) -> None:
    rss0, ticks0, t0 = rss_mb(), ticks(srv), time.monotonic()
    silent = [_handshake(srv.port, "/ws/state", rcvbuf=4096) for _ in range(8)]  # never read
    for k in range(100):  # connect, start a frame, vanish
        s = _handshake(srv.port, "/ws/obstacles" if k % 2 else "/ws/state")
        s.sendall(
            b"\x81\xfe\x01\x00" + b"\x00" * 4 + b'{"stamp": '
        )  # a masked 256-byte text frame, cut short
        _abort(s)

    async def one_good_client() -> int:
        n = 0
        async with websockets.connect(f"{srv.ws_url}/ws/state") as ws:
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                await asyncio.wait_for(ws.recv(), 2)
                n += 1
        return n

    frames = asyncio.run(one_good_client())
    elapsed = time.monotonic() - t0
    rate_hz = httpx.get(f"{srv.url}/stats").json()["rate_hz"]
    assert frames >= 0.5 * rate_hz * 2.0, f"a reading client got {frames} frames in 2 s"
    assert ticks(srv) - ticks0 >= 0.5 * rate_hz * elapsed
    r = httpx.put(f"{srv.url}/obstacles", json={"obstacles": [sphere(0.2, "after")]})
    assert r.status_code == 200
    for s in silent:
        _abort(s)
    assert rss_mb() - rss0 < MAX_RSS_GROWTH_MB


SLOW_BUFFER_BYTES = 16 << 10
SLOW_TIMEOUT_S = 1.0
SLOW_CLOSE_BUDGET_S = 12.0


@pytest.fixture(scope="module")
def slow_srv() -> Iterator[ServerThread]:
    """A server whose WebSocket send buffers are small and whose /ws/state send timeout is 1 s."""
    app = make_app(ws_send_buffer_bytes=SLOW_BUFFER_BYTES, ws_send_timeout_s=SLOW_TIMEOUT_S)
    with ServerThread(app, timeout=60) as s:
        yield s


def _frames(s: socket.socket, budget_s: float) -> Iterator[tuple[int, bytes]]:
    """Server-to-client WebSocket frames ``(opcode, payload)`` read from ``s``: up to a close frame,
    the socket's end or ``budget_s``."""
    buf = b""
    deadline = time.monotonic() + budget_s

    def need(n: int) -> bytes:
        nonlocal buf
        while len(buf) < n:
            s.settimeout(max(0.01, deadline - time.monotonic()))
            chunk = s.recv(1 << 16)
            if not chunk:
                raise EOFError
            buf += chunk
        out, buf = buf[:n], buf[n:]
        return out

    try:
        while time.monotonic() < deadline:
            b0, b1 = need(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack("!H", need(2))[0]
            elif n == 127:
                n = struct.unpack("!Q", need(8))[0]
            yield b0 & 0x0F, need(n)
            if b0 & 0x0F == 0x8:
                return
    except (EOFError, TimeoutError, OSError):
        return


def test_a_state_client_that_never_reads_is_closed_with_1008(slow_srv: ServerThread) -> None:
    """A raw client (4 KiB receive buffer) that never reads: closed with 1008 while another client
    keeps its 50 Hz and the control loop keeps ticking; the close frame is the last thing it gets."""
    seen: list[dict[str, Any]] = []
    good_frames = [0]
    done = threading.Event()

    def watch_state() -> None:  # the reading client, in its own thread and event loop
        async def watch() -> None:
            async with websockets.connect(f"{slow_srv.ws_url}/ws/state") as ws:
                while not done.is_set():
                    body = json.loads(await asyncio.wait_for(ws.recv(), 5))
                    good_frames[0] += 1
                    seen.extend(body["events"])

        asyncio.run(watch())

    watcher = threading.Thread(target=watch_state)
    watcher.start()
    try:
        time.sleep(0.2)
        ticks0, frames0 = ticks(slow_srv), good_frames[0]
        silent = _handshake(slow_srv.port, "/ws/state", rcvbuf=4096)
        me = f"127.0.0.1:{silent.getsockname()[1]}"
        t0 = time.monotonic()
        closed_after = None
        while time.monotonic() - t0 < SLOW_CLOSE_BUDGET_S:
            if any(e["kind"] == "client_closed" and (e["data"] or {}).get("client") == me for e in seen):
                closed_after = time.monotonic() - t0
                break
            time.sleep(0.05)
        elapsed = time.monotonic() - t0
        ticked, got = ticks(slow_srv) - ticks0, good_frames[0] - frames0
        # Now read what the server queued: state frames, then the close frame.
        frames = list(_frames(silent, 5.0))
        _abort(silent)
    finally:
        done.set()
        watcher.join(timeout=10)
    queued = sum(len(p) for _, p in frames)
    print(f"never-reading client closed after {closed_after} s; {len(frames)} frames, {queued} bytes queued")
    assert closed_after is not None, f"not closed within {SLOW_CLOSE_BUDGET_S} s"
    assert closed_after >= SLOW_TIMEOUT_S
    assert frames and frames[-1][0] == 0x8, [op for op, _ in frames[-3:]]
    assert struct.unpack("!H", frames[-1][1][:2])[0] == 1008
    assert all(op == 0x1 for op, _ in frames[:-1])  # state frames (text)
    assert queued < 16 * SLOW_BUFFER_BYTES, f"{queued} bytes were queued for a client that read nothing"
    rate_hz = httpx.get(f"{slow_srv.url}/stats").json()["rate_hz"]
    assert got >= 0.5 * rate_hz * elapsed, f"the reading client got {got} frames in {elapsed:.1f} s"
    assert ticked >= 0.5 * rate_hz * elapsed, "the control loop stalled"
