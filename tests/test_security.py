"""Security: the token on every write route and WebSocket, CORS, the body limit, no stack traces.

The write routes are found from ``app.routes``: every route with a method other than GET is a
write unless it is listed in :data:`READ_ONLY_POSTS` (pure computations, open like the GETs,
and tested here not to change the world or start a task), so a new write route is covered
without editing this file.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute
from fastapi.testclient import TestClient
from server_fixtures import make_app
from starlette.websockets import WebSocketDisconnect

from server.main import create_app
from server.settings import Settings

TOKEN = "reliability-token"
GOOD = {"Authorization": f"Bearer {TOKEN}"}
BAD_HEADERS = {
    "missing": {},
    "wrong": {"Authorization": "Bearer wrong"},
    "not bearer": {"Authorization": TOKEN},
}
READ_ONLY_POSTS = {"/fk", "/path", "/reconfigure", "/plan"}


def _walk(routes: list[Any]) -> Iterator[Any]:
    """Every route, inside included routers too (FastAPI >= 0.16x keeps them as ``_IncludedRouter``)."""
    for r in routes:
        inner = getattr(r, "original_router", None)
        if inner is not None:
            yield from _walk(inner.routes)
        else:
            yield r


_APP = create_app(Settings(), start_viewer=False)  # a schema-only app: its lifespan never runs
_ROUTES = list(_walk(_APP.routes))
WRITES = sorted(
    (method, r.path)
    for r in _ROUTES
    if isinstance(r, APIRoute)
    for method in (r.methods or set()) - {"GET", "HEAD"}
    if not (method == "POST" and r.path in READ_ONLY_POSTS)
)
READS = sorted(
    (method, r.path)
    for r in _ROUTES
    if isinstance(r, APIRoute)
    for method in r.methods or set()
    if method == "GET" or (method == "POST" and r.path in READ_ONLY_POSTS)
)
WEBSOCKETS = sorted(r.path for r in _ROUTES if isinstance(r, APIWebSocketRoute))
TRACE_MARKERS = re.compile(r'Traceback|File "|\.py\b|/work/|site-packages|line \d+')


def concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "no-such-id", path)


@pytest.fixture(scope="module")
def authed() -> Iterator[TestClient]:
    with TestClient(make_app(token=TOKEN), raise_server_exceptions=False) as c:
        yield c


def test_the_route_table_is_what_this_file_expects() -> None:
    assert ("PUT", "/obstacles") in WRITES and ("POST", "/tasks") in WRITES
    assert set(WEBSOCKETS) == {"/ws/obstacles", "/ws/state"}
    assert {p for _, p in READS} >= READ_ONLY_POSTS
    documented = {(m.upper(), p) for p, item in _APP.openapi()["paths"].items() for m in item}
    assert documented <= set(WRITES) | set(READS), "a documented route the walk did not find"


@pytest.mark.parametrize("how", sorted(BAD_HEADERS))
@pytest.mark.parametrize("method, path", WRITES)
def test_every_write_route_refuses_a_missing_or_wrong_token(
    authed: TestClient, method: str, path: str, how: str
) -> None:
    before = authed.get("/obstacles").json()["version"]
    r = authed.request(method, concrete(path), json={}, headers=BAD_HEADERS[how])
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"] == "Bearer" and r.json()["error"] == "Unauthorized"
    assert authed.get("/obstacles").json()["version"] == before


@pytest.mark.parametrize("method, path", WRITES)
def test_every_write_route_accepts_the_right_token(authed: TestClient, method: str, path: str) -> None:
    r = authed.request(method, concrete(path), json={}, headers=GOOD)
    assert r.status_code not in (401, 403) and r.status_code < 500, r.text


@pytest.mark.parametrize("method, path", READS)
def test_reads_stay_open_and_change_nothing(authed: TestClient, method: str, path: str) -> None:
    before = authed.get("/obstacles").json()["version"], len(authed.get("/tasks").json())
    r = authed.request(method, concrete(path), json={} if method == "POST" else None)
    assert r.status_code != 401 and r.status_code < 500, r.text
    assert (authed.get("/obstacles").json()["version"], len(authed.get("/tasks").json())) == before


@pytest.mark.parametrize("path", WEBSOCKETS)
def test_every_websocket_needs_the_token(authed: TestClient, path: str) -> None:
    for suffix, headers in (("", {}), ("?token=wrong", {}), ("", {"Authorization": "Bearer wrong"})):
        with (
            pytest.raises(WebSocketDisconnect) as info,
            authed.websocket_connect(path + suffix, headers=headers),
        ):
            pass
        assert info.value.code == 1008
    for suffix, headers in ((f"?token={TOKEN}", {}), ("", GOOD)):
        with authed.websocket_connect(path + suffix, headers=headers) as ws:
            if path == "/ws/state":
                assert "q" in ws.receive_json()
            else:
                ws.send_json({"stamp": 1.0, "obstacles": []})
                assert "version" in ws.receive_json()


@pytest.mark.parametrize("method, path", [("PUT", "/obstacles"), ("POST", "/path"), ("POST", "/tasks")])
def test_cors_is_limited_to_the_services_own_origins(authed: TestClient, method: str, path: str) -> None:
    pre = {
        "Access-Control-Request-Method": method,
        "Access-Control-Request-Headers": "authorization,content-type",
    }
    own = authed.options(path, headers={"Origin": "http://127.0.0.1:8000", **pre})
    assert own.headers.get("access-control-allow-origin") == "http://127.0.0.1:8000"
    for origin in ("http://evil.example", "http://127.0.0.1:9999", "null", "https://127.0.0.1:8000"):
        r = authed.options(path, headers={"Origin": origin, **pre})
        assert "access-control-allow-origin" not in r.headers, (origin, r.headers)
        simple = authed.get("/health", headers={"Origin": origin})
        assert "access-control-allow-origin" not in simple.headers


def test_bodies_over_the_limit_are_413_announced_or_streamed() -> None:
    with TestClient(make_app(max_body_bytes=4096), raise_server_exceptions=False) as c:
        big = b'{"obstacles": [' + b" " * 8192 + b"]}"
        r = c.put("/obstacles", content=big, headers={"content-type": "application/json"})
        assert r.status_code == 413 and r.json()["error"] == "PayloadTooLarge"

        def chunks() -> Iterator[bytes]:
            yield b'{"obstacles": ['
            for _ in range(16):
                yield b" " * 1024
            yield b"]}"

        r = c.put("/obstacles", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert c.get("/obstacles").json()["version"] == 0


def _error_responses(c: TestClient) -> list[Any]:
    return [
        c.get("/no-such-route"),
        c.post("/health"),  # 405
        c.put("/obstacles", content=b"{", headers={"content-type": "application/json"}),
        c.put("/obstacles", content=b"[" * 100_000, headers={"content-type": "application/json"}),
        c.post("/fk", json={"q": [1e9] * 6}),
        c.post("/reconfigure", json={"position": [5.0, 5.0, 5.0], "q": [0.0] * 6}),
        c.post("/path", json={"start": [9, 9, 9], "goal": [0.4, 0.1, 0.3]}),
        c.delete("/obstacles/nope"),
        c.get("/tasks/nope"),
        c.post("/replay", json={"scenario": "no-such-scenario"}),
        c.put("/obstacles", json={"obstacles": [{"id": "\u202e\x00", "kind": "box"}]}),
    ]


def test_no_error_body_carries_a_stack_trace(monkeypatch: pytest.MonkeyPatch) -> None:
    with TestClient(make_app(), raise_server_exceptions=False) as c:
        responses = _error_responses(c)

        def broken() -> None:
            raise RuntimeError(f"secret internal state at {__file__} line 1")

        monkeypatch.setattr(c.app.state.runtime.world, "snapshot", broken)  # type: ignore[attr-defined]
        responses.append(c.get("/obstacles"))
    assert responses[-1].status_code == 500 and responses[-1].json()["error"] == "InternalError"
    for r in responses:
        assert r.status_code >= 400, r.request.url
        assert not TRACE_MARKERS.search(r.text), (r.request.method, r.request.url, r.text)
        # the documented extras only: validation errors, and where a point lies (OutsideWorkspace, InObstacle)
        assert set(r.json()) <= {"error", "detail", "errors", "point", "workspace", "cell", "nearest_free"}
