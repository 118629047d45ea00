"""The API's documentation and error surface, on a real uvicorn server with the small database.

- /docs (Swagger UI) and /redoc render in headless Chromium from the service's own files: every
  request the pages make goes to the service (anything else is aborted and counted);
- each route documents only the errors it can give (401 only when the service has a token), and
  the errors it gives are documented, with one body shape ``{error, detail, ...}``;
- a WebSocket to a path that does not exist is refused with HTTP 404 (not 403);
- /fk returns every link /robot lists, the flange and the tool centre point, as the URDF has them;
- a start in collision says which link touches (or is how close to) which obstacle, and what to do;
- a stale feed with no task running says so without claiming an arm halt.
"""

from __future__ import annotations

import asyncio
import json
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
import websockets
import yourdfpy
from server_fixtures import PAPER_START_Q, make_app
from test_viewer import CHROMIUM, CHROMIUM_FLAGS

from benchmarks.harness import ServerThread
from planner import load_robot
from server.api.schemas import ErrorBody, FeedError

TOKEN = "docs-test-token-0123456789"
GOAL = [0.45, 0.25, 0.25]
BOX_ON_FOREARM = {"id": "box-1", "kind": "box", "position": [0.45, 0.0, 0.45], "size": [0.3, 0.1, 0.1]}


@pytest.fixture(scope="module")
def srv() -> Iterator[ServerThread]:
    with ServerThread(make_app(stale_after_ms=150.0), timeout=60) as s:
        yield s


@pytest.fixture(scope="module")
def http(srv: ServerThread) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=srv.url, timeout=60) as c:
        yield c


def _documented(doc: dict[str, Any], method: str, path: str) -> set[int]:
    return {int(code) for code in doc["paths"][path][method.lower()]["responses"]}


# --- the docs pages ---------------------------------------------------------------------


@pytest.mark.browser
@pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason=f"{CHROMIUM} is absent: run `make browser-deps`")
def test_docs_and_redoc_render_offline_in_headless_chromium(srv: ServerThread):
    from playwright.sync_api import Route, sync_playwright

    foreign: list[str] = []

    def only_the_service(route: Route) -> None:
        if route.request.url.startswith(srv.url):
            route.continue_()
        else:
            foreign.append(route.request.url)
            route.abort()

    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS
        )
        try:
            ctx.route("**/*", only_the_service)
            page = ctx.new_page()
            page.goto(f"{srv.url}/docs")
            op = page.locator('.opblock-post .opblock-summary-path[data-path="/reconfigure"]')
            op.wait_for(timeout=20_000)
            assert page.locator(".opblock-summary-method").first.text_content() in {
                "GET",
                "POST",
                "PUT",
                "DELETE",
            }
            assert page.locator('.opblock-get .opblock-summary-path[data-path="/health"]').count() == 1
            page.close()

            page = ctx.new_page()
            page.goto(f"{srv.url}/redoc")
            page.locator("h2", has_text="Reconfigure").first.wait_for(timeout=20_000)
            assert "OMRM" in page.locator("redoc").inner_text()
        finally:
            ctx.close()
    assert foreign == [], f"the docs pages asked for something other than the service: {foreign}"


def test_docs_assets_are_served_by_the_service(http: httpx.Client):
    for page, asset in (
        ("/docs", "swagger-ui-bundle.js"),
        ("/docs", "swagger-ui.css"),
        ("/redoc", "redoc.standalone.js"),
    ):
        html = http.get(page).text
        (url,) = re.findall(rf'["\']([^"\']*{re.escape(asset)})["\']', html)
        assert url.startswith("/"), f"{page} loads {asset} from elsewhere: {url}"
        r = http.get(url)
        assert r.status_code == 200 and len(r.content) > 50_000, (url, r.status_code)
    assert "fonts.googleapis" not in http.get("/redoc").text


# --- documented errors and the error body ----------------------------------------------------


def test_routes_document_only_the_errors_they_can_give(http: httpx.Client):
    doc = http.get("/openapi.json").json()
    assert _documented(doc, "GET", "/health") == {200, 500, 503}  # 503: the controller process is gone
    assert _documented(doc, "GET", "/robot") == {200, 500}
    assert _documented(doc, "POST", "/tasks") == {201, 403, 409, 413, 422, 500, 503}  # no token: no 401
    assert _documented(doc, "GET", "/tasks/{task_id}") == {200, 404, 500, 503}  # a str id cannot be a 422
    assert _documented(doc, "POST", "/fk") == {200, 403, 413, 422, 500}  # OMRM's 409 is not /fk's
    assert 409 in _documented(doc, "POST", "/reconfigure") and 404 not in _documented(
        doc, "POST", "/reconfigure"
    )
    for path, operations in doc["paths"].items():
        for method, operation in operations.items():
            for code, response in operation["responses"].items():
                if int(code) >= 400:
                    ref = response["content"]["application/json"]["schema"]["$ref"]
                    assert ref == "#/components/schemas/ErrorBody", (method, path, code)
    assert "HTTPValidationError" not in doc["components"]["schemas"]


def test_with_a_token_the_write_routes_document_401():
    with ServerThread(make_app(token=TOKEN)) as s:
        doc = httpx.get(f"{s.url}/openapi.json").json()
        r = httpx.post(f"{s.url}/tasks", json={"goal": GOAL})
    assert 401 in _documented(doc, "POST", "/tasks") and 401 in _documented(doc, "PUT", "/obstacles")
    assert 401 not in _documented(doc, "GET", "/health") and 401 not in _documented(doc, "GET", "/tasks")
    assert r.status_code == 401 and ErrorBody.model_validate(r.json()).detail


def _assert_error(r: httpx.Response, doc: dict[str, Any], method: str, path: str) -> dict[str, Any]:
    assert r.status_code in _documented(doc, method, path), (method, path, r.status_code, r.text)
    body = r.json()
    assert set(body) >= {"error", "detail"} and isinstance(body["detail"], str) and body["detail"], body
    ErrorBody.model_validate(body)
    return body


def test_the_errors_a_route_gives_are_documented_with_one_body_shape(http: httpx.Client):
    doc = http.get("/openapi.json").json()
    nan = '{"q": [0, NaN, 0, 0, 0, 0]}'
    bad_q = http.post("/fk", content=nan, headers={"content-type": "application/json"})
    body = _assert_error(bad_q, doc, "POST", "/fk")
    assert body["error"] == "ValidationError" and "body.q.1" in body["detail"]
    assert body["errors"][0]["loc"] == ["body", "q", 1]  # the per-field entries beside the summary
    _assert_error(
        http.post("/fk", content=b"{", headers={"content-type": "application/json"}), doc, "POST", "/fk"
    )
    _assert_error(http.get("/tasks/nope"), doc, "GET", "/tasks/{task_id}")
    _assert_error(http.delete("/obstacles/nope"), doc, "DELETE", "/obstacles/{obstacle_id}")
    foreign = http.put("/obstacles", json={"obstacles": []}, headers={"Origin": "http://evil.example"})
    assert _assert_error(foreign, doc, "PUT", "/obstacles")["error"] == "ForbiddenOrigin"
    blocked = http.post(
        "/reconfigure", json={"position": GOAL, "q": PAPER_START_Q, "obstacles": [BOX_ON_FOREARM]}
    )
    assert _assert_error(blocked, doc, "POST", "/reconfigure")["error"] == "NoCollisionFreeCandidate"
    first = http.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q})
    try:
        assert first.status_code == 201, first.text
        second = http.post("/tasks", json={"goal": GOAL})
        assert _assert_error(second, doc, "POST", "/tasks")["error"] == "TaskConflict"
    finally:
        http.delete(f"/tasks/{first.json()['id']}")
    huge = http.post("/plan", content=b"x" * ((1 << 20) + 1), headers={"content-type": "application/json"})
    _assert_error(huge, doc, "POST", "/plan")
    missing = http.get("/nope")
    assert missing.status_code == 404 and "/docs" in missing.json()["detail"]


def test_try_it_out_from_the_docs_page_is_allowed(srv: ServerThread, http: httpx.Client):
    """Swagger UI's requests come from the service's own origin: the Origin check lets them through."""
    r = http.post("/fk", json={"q": PAPER_START_Q}, headers={"Origin": srv.url, "Referer": f"{srv.url}/docs"})
    assert r.status_code == 200, r.text


def test_a_rejected_feed_frame_has_the_same_error_body(srv: ServerThread):
    async def run() -> list[dict[str, Any]]:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            answers = []
            for frame in ('{"stamp": 1.0, "obstacles": [{"id": "x", "kind": "ball"}]}', "not json"):
                await ws.send(frame)
                answers.append(json.loads(await asyncio.wait_for(ws.recv(), 5)))
            return answers

    for answer in asyncio.run(run()):
        error = FeedError.model_validate(answer)
        assert isinstance(answer["detail"], str) and error.error in {"ValidationError", "MalformedJSON"}


# --- WebSockets -----------------------------------------------------------------------------------


def test_an_unknown_websocket_path_is_a_404_naming_the_real_ones(srv: ServerThread):
    async def run() -> tuple[int, bytes]:
        with pytest.raises(websockets.InvalidStatus) as refused:
            async with websockets.connect(f"{srv.ws_url}/ws/nope", open_timeout=5):
                pass
        async with websockets.connect(f"{srv.ws_url}/ws/state", open_timeout=5) as ws:
            assert "q" in json.loads(await asyncio.wait_for(ws.recv(), 5))  # the real ones still open
        return refused.value.response.status_code, refused.value.response.body or b""

    status, body = asyncio.run(run())
    assert status == 404
    error = json.loads(body)
    assert error["error"] == "Not Found" and "/ws/nope" in error["detail"]
    assert "/ws/obstacles" in error["detail"] and "/ws/state" in error["detail"]


# --- /fk frames ----------------------------------------------------------------------------------


def test_fk_returns_every_listed_link_the_flange_and_the_tcp_as_the_urdf_has_them(http: httpx.Client, rng):
    robot = http.get("/robot").json()
    urdf = yourdfpy.URDF.load(str(load_robot("ur5e").urdf_path))
    for q in (PAPER_START_Q, rng.uniform(-np.pi, np.pi, 6).tolist()):
        body = http.post("/fk", json={"q": q}).json()
        assert set(body["frames"]) >= {*robot["links"], "flange", "tcp"}, sorted(body["frames"])
        np.testing.assert_allclose(body["frames"]["tcp"]["position"], body["tool_position"], atol=1e-12)
        np.testing.assert_allclose(body["frames"]["tcp"]["wxyz"], body["tool_orientation"], atol=1e-12)
        urdf.update_cfg(dict(zip(robot["joints"], q, strict=True)))
        for name, frame in body["frames"].items():
            T = urdf.get_transform(name, "base_link")
            np.testing.assert_allclose(frame["position"], T[:3, 3], atol=1e-9, err_msg=name)
            w, x, y, z = frame["wxyz"]
            R = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                ]
            )
            np.testing.assert_allclose(R, T[:3, :3], atol=1e-9, err_msg=name)


# --- messages ------------------------------------------------------------------------------------


def test_a_start_in_collision_names_the_link_the_obstacle_and_what_to_do(http: httpx.Client):
    r = http.post("/plan", json={"q_start": PAPER_START_Q, "goal": GOAL, "obstacles": [BOX_ON_FOREARM]})
    assert r.status_code == 409 and r.json()["error"] == "StartInCollision", r.text
    detail = r.json()["detail"]
    assert "forearm_link is in contact with obstacle 'box-1'" in detail, detail
    assert "move the arm clear" in detail and "FCL" not in detail and "-1.0000" not in detail

    ball = {"id": "ball", "kind": "sphere", "position": [0.42, 0.10, 0.10], "radius": 0.05}
    r = http.post(
        "/plan", json={"q_start": PAPER_START_Q, "goal": GOAL, "obstacles": [ball], "safety_distance": 0.3}
    )
    assert r.status_code == 409, r.text
    found = re.search(
        r"too close: its (\w+) is ([\d.]+) cm from obstacle 'ball' \(safety distance 30 cm\)",
        r.json()["detail"],
    )
    assert found is not None, r.json()["detail"]
    assert 0.0 < float(found.group(2)) < 30.0


def _feed_stale_events(srv: ServerThread, after: int) -> list[Any]:
    rt = srv.server.config.app.state.runtime
    return [e for e in rt.state.snapshot().events if e.kind == "feed_stale" and e.id > after]


def _let_the_feed_go_stale(srv: ServerThread) -> None:
    async def one_frame() -> None:
        async with websockets.connect(f"{srv.ws_url}/ws/obstacles", open_timeout=5) as ws:
            await ws.send(json.dumps({"stamp": time.time(), "obstacles": []}))
            await asyncio.wait_for(ws.recv(), 5)

    asyncio.run(one_frame())


def _wait_for_stale(srv: ServerThread, after: int) -> Any:
    deadline = time.monotonic() + 10
    while not (events := _feed_stale_events(srv, after)):
        assert time.monotonic() < deadline, "no feed_stale event"
        time.sleep(0.05)
    return events[0]


def test_feed_stale_claims_a_halt_only_while_a_task_runs(srv: ServerThread, http: httpx.Client):
    rt = srv.server.config.app.state.runtime
    last = max((e.id for e in rt.state.snapshot().events), default=0)
    _let_the_feed_go_stale(srv)
    idle = _wait_for_stale(srv, last)
    assert "feed stale" in idle.message and "halted" not in idle.message, idle.message

    task = http.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q}).json()
    try:
        _let_the_feed_go_stale(srv)
        running = _wait_for_stale(srv, idle.id)
        assert "arm halted" in running.message, running.message
    finally:
        http.delete(f"/tasks/{task['id']}")
