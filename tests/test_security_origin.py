"""Security of the control surface next to a person: Origin checks on every WebSocket (ours and the
viewer's), no command path without the token (the viewer is view-only then), the token accepted as a
WebSocket subprotocol and never written to the log.

A real ``hybrid-planner serve`` process (``ServiceProcess``) with a token and the viewer, driven by real
WebSocket clients (the ``websockets`` package); the token-less loopback set-up in-process
(``ServerThread``). All traffic goes to 127.0.0.1.
"""

from __future__ import annotations

import asyncio
import shutil
import tempfile
import time
from collections.abc import Iterator

import httpx
import msgspec
import pytest
import viser
import zstandard
from server_fixtures import SMALL_STEP_DEG, small_database
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus
from websockets.typing import Origin, Subprotocol

from benchmarks.harness import ServerThread, ServiceProcess, free_port
from server.main import create_app
from server.settings import Settings

TOKEN = "origin-test-token-5f2c9a"
FOREIGN = "http://evil.example"
VISER_SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")
# Widgets through which a viewer client could start, stop or change a task, a replay or a setting.
COMMAND_WIDGETS = {
    "GuiButtonMessage",
    "GuiButtonGroupMessage",
    "GuiSliderMessage",
    "GuiMultiSliderMessage",
    "GuiNumberMessage",
    "GuiTextMessage",
    "GuiDropdownMessage",
    "GuiVector2Message",
    "GuiVector3Message",
    "GuiRgbMessage",
    "GuiRgbaMessage",
    "GuiUploadButtonMessage",
    "TransformControlsMessage",
}


@pytest.fixture(scope="module")
def service() -> Iterator[ServiceProcess]:
    env = {
        "HYBRID_PLANNER_TOKEN": TOKEN,
        "HYBRID_PLANNER_DB_STEP_DEG": str(SMALL_STEP_DEG),
        "HYBRID_PLANNER_WARM_UP": "false",
    }
    with ServiceProcess(env=env, viewer=True, timeout=180) as svc:
        deadline = time.monotonic() + 30  # it announces its URLs just before uvicorn listens
        while time.monotonic() < deadline:
            try:
                httpx.get(f"{svc.url}/health", timeout=5)
                break
            except httpx.TransportError:
                time.sleep(0.1)
        yield svc


def _url(svc: ServiceProcess, endpoint: str) -> str:
    return f"ws://127.0.0.1:{svc.viewer_port}/" if endpoint == "viewer" else f"{svc.ws_url}{endpoint}"


def _own_origins(svc: ServiceProcess, endpoint: str) -> list[str]:
    port = svc.viewer_port if endpoint == "viewer" else svc.port
    return [f"http://127.0.0.1:{port}", f"http://localhost:{port}"]


async def _first_frame(
    url: str, *, origin: str | None = None, subprotocols: list[str] | None = None, headers: dict | None = None
) -> tuple[str | bytes, str | None]:
    """Open ``url``, return its first frame (the viewer: after a message, the feed: its ack) and subprotocol."""
    async with connect(
        url,
        origin=Origin(origin) if origin is not None else None,
        subprotocols=[Subprotocol(p) for p in subprotocols] if subprotocols else None,
        additional_headers=headers,
        proxy=None,
        max_size=None,
        open_timeout=20,
    ) as ws:
        if "/ws/obstacles" in url:
            await ws.send('{"stamp": 0.0, "obstacles": []}')
        frame = await asyncio.wait_for(ws.recv(), 20)
        return frame, ws.subprotocol


def _open(svc: ServiceProcess, endpoint: str, origin: str | None) -> str | bytes:
    if endpoint == "viewer":
        frame, _ = asyncio.run(
            _first_frame(_url(svc, endpoint), origin=origin, subprotocols=[VISER_SUBPROTOCOL])
        )
    else:
        auth = {"Authorization": f"Bearer {TOKEN}"}
        frame, _ = asyncio.run(_first_frame(_url(svc, endpoint), origin=origin, headers=auth))
    return frame


ENDPOINTS = ["/ws/obstacles", "/ws/state", "viewer"]


@pytest.mark.parametrize("endpoint", ENDPOINTS)
@pytest.mark.parametrize("origin", [FOREIGN, "null", "http://127.0.0.1.evil.example"])
def test_a_foreign_origin_is_refused_with_403(service: ServiceProcess, endpoint: str, origin: str) -> None:
    with pytest.raises(InvalidStatus) as refused:
        _open(service, endpoint, origin)  # with the right token for our sockets: the origin alone refuses
    assert refused.value.response.status_code == 403


@pytest.mark.parametrize("endpoint", ENDPOINTS)
def test_the_own_origins_and_no_origin_are_accepted(service: ServiceProcess, endpoint: str) -> None:
    for origin in [*_own_origins(service, endpoint), None]:
        assert _open(service, endpoint, origin), f"{endpoint} with origin {origin}: no frame"


def test_the_viewer_socket_refuses_the_apis_origin(service: ServiceProcess) -> None:
    """The viewer's page (also inside the landing page's frame) has the viewer's origin, never the API's."""
    with pytest.raises(InvalidStatus) as refused:
        _open(service, "viewer", f"http://127.0.0.1:{service.port}")
    assert refused.value.response.status_code == 403


def test_a_foreign_origin_changes_nothing(service: ServiceProcess) -> None:
    """The refused feed frame never reached the world: its version stays where it was."""
    before = httpx.get(f"{service.url}/health", timeout=10).json()["world_version"]
    with pytest.raises(InvalidStatus):
        _open(service, "/ws/obstacles", FOREIGN)
    assert httpx.get(f"{service.url}/health", timeout=10).json()["world_version"] == before


def test_an_origin_in_the_allow_list_is_accepted_on_every_socket() -> None:
    """``HYBRID_PLANNER_CORS_ORIGINS`` extends the own origins for our sockets and the viewer's."""
    extra = "http://operator.example:9000"
    db = small_database()
    settings = Settings(viewer_port=free_port(), warm_up=False, cors_origins=[extra + "/"])
    app = create_app(settings, robot=db.robot, database=db)
    with ServerThread(app) as srv:
        viewer = f"ws://127.0.0.1:{app.state.runtime.viewer.port}/"
        for url, subprotocols in ((f"{srv.ws_url}/ws/state", None), (viewer, [VISER_SUBPROTOCOL])):
            assert asyncio.run(_first_frame(url, origin=extra, subprotocols=subprotocols))[0]
            with pytest.raises(InvalidStatus) as refused:
                asyncio.run(_first_frame(url, origin=FOREIGN, subprotocols=subprotocols))
            assert refused.value.response.status_code == 403


# --- the token as a subprotocol, and never in the log ------------------------------------------------


def test_the_token_in_a_subprotocol_is_accepted(service: ServiceProcess) -> None:
    url = _url(service, "/ws/state")
    frame, chosen = asyncio.run(_first_frame(url, subprotocols=["hybrid-planner", f"bearer.{TOKEN}"]))
    assert '"q"' in str(frame) and chosen == "hybrid-planner"  # what a browser needs to see selected
    frame, chosen = asyncio.run(_first_frame(url, subprotocols=[f"bearer.{TOKEN}"]))
    assert '"q"' in str(frame) and chosen is None
    with pytest.raises(InvalidStatus) as refused:
        asyncio.run(_first_frame(url, subprotocols=["hybrid-planner", "bearer.wrong"]))
    assert refused.value.response.status_code == 403


def test_the_token_never_appears_in_the_log(service: ServiceProcess) -> None:
    url = f"{_url(service, '/ws/state')}?token={TOKEN}"
    frame, _ = asyncio.run(_first_frame(url))
    assert '"q"' in str(frame)  # accepted
    deadline = time.monotonic() + 10
    while "/ws/state?token=" not in "".join(service.output) and time.monotonic() < deadline:
        time.sleep(0.05)  # the drain thread reads the service's output
    out = "".join(service.output)
    assert "/ws/state?token=" in out and "[accepted]" in out, out[-2000:]
    assert TOKEN not in out


# --- no command path in the viewer without the token ------------------------------------------------


def _decode(frame: bytes) -> list[dict]:
    """viser's wire frame: 8-byte sizes (decompressed, compressed), zstd msgpack, then binary buffers."""
    size, compressed = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + compressed], max_output_size=size)
    return list(msgspec.msgpack.decode(inner)["messages"])


async def _viewer_widgets(port: int) -> set[tuple[str, str | None]]:
    """(message type, label) of everything a plain viser client gets up to the end of the replay."""
    seen: set[tuple[str, str | None]] = set()
    async with connect(
        f"ws://127.0.0.1:{port}/", subprotocols=[VISER_SUBPROTOCOL], proxy=None, max_size=None
    ) as ws:
        while ("ReplayDoneMessage", None) not in seen:
            frame = await asyncio.wait_for(ws.recv(), 20)
            assert isinstance(frame, bytes)
            for m in _decode(frame):
                seen.add((m["type"], (m.get("props") or {}).get("label")))
    return seen


def test_with_a_token_the_viewer_offers_no_controls(service: ServiceProcess) -> None:
    seen = asyncio.run(_viewer_widgets(service.viewer_port))
    assert any(kind == "GuiMarkdownMessage" for kind, _ in seen)  # the status line: the GUI was sent
    assert not {kind for kind, _ in seen} & COMMAND_WIDGETS, sorted(seen, key=str)


def test_on_tokenless_loopback_the_viewer_offers_its_controls() -> None:
    """The default set-up (loopback, no token) keeps the controls: the check above can see them."""
    db = small_database()
    app = create_app(Settings(viewer_port=free_port(), warm_up=False), robot=db.robot, database=db)
    with ServerThread(app):
        seen = asyncio.run(_viewer_widgets(app.state.runtime.viewer.port))
    assert ("GuiButtonMessage", "Start task") in seen
    assert {kind for kind, _ in seen} & {"GuiSliderMessage", "TransformControlsMessage"}


# --- the landing page with a token, in a browser ------------------------------------------------------

CHROMIUM = "/usr/bin/chromium"


@pytest.mark.browser
@pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason=f"{CHROMIUM} is absent: run `make browser-deps`")
def test_the_landing_page_streams_with_the_token_as_a_subprotocol() -> None:
    """Chromium fails a handshake whose answer selects no subprotocol: the server must select one."""
    from playwright.sync_api import sync_playwright

    db = small_database()
    app = create_app(Settings(token=TOKEN, warm_up=False), robot=db.robot, database=db, start_viewer=False)
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
    ]
    with ServerThread(app) as srv, sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=flags
        )
        try:
            page = ctx.new_page()
            page.goto(f"{srv.url}/?token={TOKEN}")
            page.wait_for_function("document.getElementById('conn').textContent === 'live'", timeout=15_000)
            assert page.locator("#tool").text_content() not in ("", "–")  # state frames arrive
        finally:
            ctx.close()


# --- HTTP requests that may change something ---------------------------------------------------


@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("POST", "/tasks", {"goal": [0.45, 0.25, 0.25]}),
        (
            "PUT",
            "/obstacles",
            {"obstacles": [{"id": "p", "kind": "sphere", "position": [0.5, 0, 0.3], "radius": 0.1}]},
        ),
        ("POST", "/replay", {"scenario": "paper-sim-1"}),
        ("DELETE", "/tasks/none", None),
    ],
)
def test_a_write_from_a_foreign_origin_is_refused_whatever_its_content_type(method, path, body):
    with ServerThread(
        create_app(Settings(), robot=small_database().robot, database=small_database(), start_viewer=False)
    ) as srv:
        with httpx.Client(base_url=srv.url, timeout=30) as http:
            version = http.get("/obstacles").json()["version"]
            # text/plain needs no CORS preflight: the browser would send it as it is
            content = None if body is None else msgspec.json.encode(body)
            for headers in ({"Origin": FOREIGN, "Content-Type": "text/plain"}, {"Origin": FOREIGN}):
                r = http.request(method, path, content=content, headers=headers)
                assert r.status_code == 403 and r.json()["error"] == "ForbiddenOrigin", r.text
            assert http.get("/tasks").json() == [] and not http.get("/replay").json()["running"]
            assert http.get("/obstacles").json()["version"] == version
            own = {"Origin": srv.url, "Content-Type": "application/json"}
            assert http.request(method, path, content=content, headers=own).status_code != 403
            assert (
                http.request(
                    method, path, content=content, headers={"Content-Type": "application/json"}
                ).status_code
                != 403
            )
