"""What the obstacle feed answers: every frame exactly one answer, judged against the world it arrives to.

A real uvicorn server on a free loopback port, a real `websockets` client. Frames are sent back to
back in one TCP segment (``TCP_CORK``), behind a no-op frame as a running feed would send, so the
server reads the later ones while it is still busy with the first and applies them together: the
answers must still be those of applying each frame alone, in order (an ack naming its stamp, or an
error naming its stamp), and the world must be the one that sequence leaves.
"""

from __future__ import annotations

import asyncio
import json
import socket
from collections import Counter
from typing import Any

import httpx
import pytest
import websockets
from server_fixtures import make_app
from test_server_ws import person as ws_person

from benchmarks.harness import ServerThread

LIMIT = 64  # the world's obstacle limit (server.live.world.MAX_WORLD_OBSTACLES)
ROUNDS = 5  # back-to-back exchanges per test: each one is read as a batch far more often than not
PAUSE_S = 0.02  # before each exchange, as between a 50 Hz feed's frames [s]


@pytest.fixture(scope="module")
def srv():
    with ServerThread(make_app()) as s:
        yield s


def sphere(i: str, x: float = 0.8) -> dict[str, Any]:
    return {"id": i, "kind": "sphere", "position": [x, 0.6, 0.3], "radius": 0.05, "role": "object"}


def person(i: str, x: float = 0.7) -> dict[str, Any]:
    return {**ws_person(x, i), "role": "person"}


def answered(body: dict[str, Any]) -> list[float | None]:
    """The stamps one reply answers: an ack's ``stamps`` (only ``stamp`` when it names no others), an error's ``stamp``."""
    if "version" in body:
        return list(body.get("stamps") or [body["stamp"]])
    return [body.get("stamp")]


async def exchange(
    ws: Any, frames: list[str], stamps: list[float], timeout: float = 10.0
) -> dict[float, list]:
    """Send ``frames`` back to back, then read replies until every stamp in ``stamps`` has one.

    Waits ``PAUSE_S`` first, so the server's reader starts the exchange fresh, as it starts a
    frame of a running feed. Returns every reply by the stamps it answers (a stamp answered twice has two entries). A stamp
    left unanswered after ``timeout`` [s] of silence fails the test.
    """
    await asyncio.sleep(PAUSE_S)
    sock = ws.transport.get_extra_info("socket")
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 1)  # hold the frames back, send them together
    try:
        for f in frames:
            await ws.send(f)
    finally:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 0)
    got: dict[float, list] = {}
    while any(s not in got for s in stamps):
        try:
            body = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        except TimeoutError:
            missing = [s for s in stamps if s not in got]
            pytest.fail(f"no answer for stamps {missing[:10]}; answered: {sorted(got)[:20]}")
        for s in answered(body):
            got.setdefault(s, []).append(body)
    return got


async def world(srv: ServerThread) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=srv.url, timeout=10) as http:
        return (await http.get("/obstacles")).json()


def frame(stamp: float, **body: Any) -> str:
    return json.dumps({"stamp": stamp, **body})


def noop(stamp: float) -> str:
    """A valid frame that changes no obstacle (removing an id that is not there)."""
    return frame(stamp, remove=["not-there"])


def test_two_valid_deltas_back_to_back_are_answered_each_and_the_first_is_applied(srv):
    """A upserts 40 (a person among them), B 40 others: 80 is over the limit of 64, so B is
    invalid against the world A leaves and gets its own error with its own stamp; A is applied
    and acknowledged, and its person is in the world."""

    async def run() -> None:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            base = 10.0
            await exchange(ws, [frame(base, obstacles=[])], [base])
            for k in range(ROUNDS):
                lead, a, b = base + 0.5 + 3 * k, base + 1 + 3 * k, base + 2 + 3 * k
                ups_a = [person(f"a{k}-person")] + [sphere(f"a{k}-{i}", 0.5 + 0.01 * i) for i in range(39)]
                ups_b = [sphere(f"b{k}-{i}", 0.5 + 0.01 * i) for i in range(40)]
                sent = [noop(lead), frame(a, upsert=ups_a), frame(b, upsert=ups_b)]
                got = await exchange(ws, sent, [lead, a, b])
                assert [len(got[s]) for s in (lead, a, b)] == [1, 1, 1], got  # exactly one answer each
                ack, err = got[a][0], got[b][0]
                assert "version" in ack, f"round {k}: frame A was refused: {ack}"
                assert err.get("error") == "InvalidObstacle" and err["stamp"] == b, err
                assert f"at most {LIMIT}" in err["detail"]
                w = await world(srv)
                assert w["version"] >= ack["version"]
                ids = {o["id"] for o in w["obstacles"]}
                assert {o["id"] for o in ups_a} <= ids and not ids & {o["id"] for o in ups_b}
                assert len(ids) == 40
                roles = {o["id"]: o["role"] for o in w["obstacles"]}
                assert roles[f"a{k}-person"] == "person"
                clear = base + 3 + 3 * k
                reply = await exchange(ws, [frame(clear, remove=sorted(ids))], [clear])
                assert "version" in reply[clear][0], reply

    asyncio.run(run())


@pytest.mark.parametrize("bad", ["over the limit", "schema"])
def test_an_invalid_frame_between_two_valid_ones_gets_the_only_error(srv, bad):
    """V1 (30 upserts), X, V2 (a person), back to back: only X's stamp gets an error, V1 and V2
    are applied. X is either invalid against the world V1 leaves (40 more: 70 > 64) or fails the
    schema (a negative radius)."""

    async def run() -> None:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            base = 100.0
            await exchange(ws, [frame(base, obstacles=[])], [base])
            for k in range(ROUNDS):
                lead, v1, x, v2, reset = (base + 5 * k + d for d in (0.5, 1, 2, 3, 4))
                ups_v1 = [sphere(f"v{k}-{i}", 0.5 + 0.01 * i) for i in range(30)]
                if bad == "schema":
                    ups_x = [{**sphere(f"x{k}-0"), "radius": -1.0}]
                else:
                    ups_x = [sphere(f"x{k}-{i}") for i in range(40)]
                frames = [
                    noop(lead),
                    frame(v1, upsert=ups_v1),
                    frame(x, upsert=ups_x),
                    frame(v2, upsert=[person(f"p{k}")]),
                ]
                got = await exchange(ws, frames, [lead, v1, x, v2])
                assert [len(got[s]) for s in (lead, v1, x, v2)] == [1, 1, 1, 1], got
                assert "version" in got[v1][0] and "version" in got[v2][0], got
                err = got[x][0]
                expected = "ValidationError" if bad == "schema" else "InvalidObstacle"
                assert err.get("error") == expected and err["stamp"] == x, err
                ids = {o["id"] for o in (await world(srv))["obstacles"]}
                assert ids == {o["id"] for o in ups_v1} | {f"p{k}"}
                reply = await exchange(ws, [frame(reset, obstacles=[])], [reset])
                assert "version" in reply[reset][0], reply

    asyncio.run(run())


def _flood(n: int) -> tuple[list[str], list[float], dict[float, str], dict[str, float]]:
    """``n`` frames, the answer each must get applied alone in order ("ack" or an error kind),
    and the world (id -> x) that sequence leaves.

    A pool of 20 spheres is moved, removed and put back; every 7th frame adds 50 new ones (over
    the limit of 64 whenever 15 or more of the pool are there) and every 11th has a negative
    radius (a schema error).
    """
    frames, stamps, expect = [], [], {}
    model: dict[str, float] = {}
    for k in range(n):
        s = 1000.0 + k
        if k == 0:
            body: dict[str, Any] = {"obstacles": [sphere(f"p{i}", 0.5 + 0.01 * i) for i in range(20)]}
        elif k % 11 == 5:
            body = {"upsert": [{**sphere("p0"), "radius": -1.0}]}
        elif k % 7 == 3:
            body = {"upsert": [sphere(f"big{k}-{i}") for i in range(50)]}
        elif k % 5 == 1:
            body = {"remove": [f"p{(k // 5) % 20}"]}
        else:
            body = {"upsert": [sphere(f"p{k % 20}", 0.5 + 0.001 * k)]}
        if k % 11 == 5:
            expect[s] = "ValidationError"
        else:
            after = {} if "obstacles" in body else dict(model)
            for i in body.get("remove", []):
                after.pop(i, None)
            for o in body.get("obstacles", []) + body.get("upsert", []):
                after[o["id"]] = o["position"][0]
            ok = len(after) <= LIMIT
            expect[s] = "ack" if ok else "InvalidObstacle"
            if ok:
                model = after
        frames.append(frame(s, **body))
        stamps.append(s)
    return frames, stamps, expect, model


def test_a_flood_answers_every_stamp_exactly_once_as_if_applied_one_by_one(srv):
    n = 600
    frames, stamps, expect, model = _flood(n)
    assert 0 < Counter(expect.values())["InvalidObstacle"] < n // 5  # the flood exercises both answers

    async def run() -> dict[float, list]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            return await exchange(ws, frames, stamps, timeout=15.0)

    got = asyncio.run(run())
    assert set(got) == set(stamps)
    repeated = {s: len(v) for s, v in got.items() if len(v) != 1}
    assert not repeated, f"stamps answered more than once: {repeated}"
    kinds = {s: ("ack" if "version" in v[0] else v[0]["error"]) for s, v in got.items()}
    wrong = {s: (kinds[s], expect[s]) for s in stamps if kinds[s] != expect[s]}
    assert not wrong, (
        f"{len(wrong)} frames answered otherwise than applied alone: {dict(list(wrong.items())[:5])}"
    )
    acks = {v[0]["version"]: v[0] for s, v in got.items() if kinds[s] == "ack"}  # one ack per version
    assert all(
        a["superseded"] == len(a["stamps"]) - 1 and a["stamp"] == a["stamps"][-1] for a in acks.values()
    )
    assert sum(len(a["stamps"]) for a in acks.values()) == Counter(kinds.values())["ack"]
    w = asyncio.run(world(srv))
    assert {o["id"]: o["position"][0] for o in w["obstacles"]} == pytest.approx(model)
    assert w["stamp"] == max(s for s in stamps if expect[s] == "ack")
