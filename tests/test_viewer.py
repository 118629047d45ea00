"""server.viewer.scene: viser starts on a free port, draws robot, obstacles, path and ghosts, stops and frees
the port; and a headless-Chromium check that the landing page and the viewer really render."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_fixtures import HOME_Q, small_database

from benchmarks.harness import ServerThread, free_port, port_is_free
from planner import link_frames, make_obstacle
from server.live.state import OperatorInputs, RobotState
from server.live.world import World
from server.main import create_app
from server.settings import Settings
from server.viewer import scene as viewer_module
from server.viewer.scene import Viewer

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def person(x: float = 0.5, radius: float = 0.15):
    return make_obstacle("person-1", "capsule", [x, 0.3, 0.7], radius=radius, length=0.9)


@pytest.fixture()
def parts(ur5e):
    return World(), RobotState(ur5e), OperatorInputs(0.02)


@pytest.fixture()
def viewer(ur5e, parts):
    world, state, operator = parts
    port = free_port()
    v = Viewer(ur5e, world, state, operator, port=port, rate_hz=30)
    v.start()
    yield v
    v.stop()
    assert port_is_free(port), "viser still holds its port after stop()"


def test_starts_on_the_requested_port_and_stop_frees_it(ur5e, parts):
    port = free_port()
    for _ in range(2):  # a second start on the same port works: the first stop released it
        v = Viewer(ur5e, *parts, port=port)
        v.start()
        assert v.port == port and not port_is_free(port)
        v.stop()
        assert port_is_free(port)
        assert v.server is None


def test_robot_follows_the_state(viewer, ur5e, parts):
    _, state, _ = parts
    for q in (HOME_Q, HOME_Q + np.array([0.4, -0.2, 0.3, 0.1, -0.5, 0.2])):
        state.set_q(q)
        viewer.refresh()
        F = link_frames(ur5e, q)[0]
        for i, name in enumerate(ur5e.frame_names):
            if name in viewer.links:
                np.testing.assert_allclose(viewer.node(f"/robot/{name}").position, F[i, :3, 3], atol=1e-6)
    assert set(viewer.links) == set(ur5e.links)  # every link with a visual, gripper included


def test_the_viewer_thread_refreshes_by_itself(viewer, parts):
    _, state, _ = parts
    start = viewer.draws
    state.set_q(HOME_Q + 0.3)
    time.sleep(0.3)
    assert viewer.draws - start >= 4
    node = viewer.node("/robot/wrist_3_link")
    before = np.array(node.position)
    state.set_q(HOME_Q - 0.3)
    time.sleep(0.15)
    assert not np.allclose(node.position, before)


def test_obstacles_follow_the_world(viewer, parts):
    world, _, _ = parts
    world.replace(
        (
            person(),
            make_obstacle("table", "box", [0, 0.6, 0.2], size=[0.8, 0.4, 0.05]),
            make_obstacle("ball", "sphere", [0.3, -0.3, 0.4], radius=0.05),
            make_obstacle("post", "cylinder", [-0.4, 0, 0.5], radius=0.05, length=1.0),
        )
    )
    viewer.refresh()
    assert viewer.drawn_obstacles == ("person-1", "table", "ball", "post")
    handle = viewer.node("/obstacles/person-1")
    world.upsert((person(x=0.7),))  # moved: the same node, a new pose
    viewer.refresh()
    assert viewer.node("/obstacles/person-1") is handle
    np.testing.assert_allclose(handle.position, [0.7, 0.3, 0.7])
    world.upsert((person(x=0.7, radius=0.3),))  # reshaped: drawn anew
    viewer.refresh()
    assert viewer.node("/obstacles/person-1") is not handle
    world.remove("table")
    viewer.refresh()
    assert viewer.drawn_obstacles == ("person-1", "ball", "post")
    world.clear()
    viewer.refresh()
    assert viewer.drawn_obstacles == ()


def test_path_start_and_goal_markers(viewer, parts):
    _, state, _ = parts
    state.set_path(
        [[0.4, -0.3, 0.3], [0.45, 0.0, 0.35], [0.4, 0.3, 0.3]], start=[0.4, -0.3, 0.3], goal=[0.4, 0.3, 0.3]
    )
    viewer.refresh()
    assert len(viewer.node("/path")) == 4  # line, waypoints, start, goal
    state.set_path(None)
    viewer.refresh()
    assert viewer.node("/path") == ()


def test_reconfiguration_flashes_a_ghost_for_a_moment(viewer, parts, monkeypatch):
    _, state, _ = parts
    monkeypatch.setattr(viewer_module, "FLASH_S", 0.2)
    assert not viewer.ghost_visible
    state.record_reconfiguration(HOME_Q + 0.5, HOME_Q, ("forearm_link", "wrist_1_link"))
    viewer.refresh()
    assert viewer.ghost_visible and viewer.node("/ghost").visible
    assert viewer.node("/ghost/forearm_link").visible and not viewer.node("/ghost/base_link").visible
    time.sleep(0.3)
    viewer.refresh()
    assert not viewer.ghost_visible and not viewer.node("/ghost").visible
    viewer.flash_reconfiguration(HOME_Q, HOME_Q + 0.1)  # direct call, every link
    viewer.refresh()
    assert all(viewer.node(f"/ghost/{lk}").visible for lk in viewer.links)


def test_collision_capsules_toggle(viewer, ur5e):
    capsules = viewer.node("/robot/collision")
    assert len(capsules) == ur5e.n_capsules and not any(c.visible for c in capsules)
    viewer.show_collision = True
    assert all(c.visible for c in capsules)
    viewer.show_collision = False
    assert not any(c.visible for c in capsules)


def test_gui_hooks_reach_the_app(viewer, parts):
    _, _, operator = parts
    started: list[np.ndarray] = []
    stopped: list[bool] = []
    moved: list[np.ndarray] = []
    viewer.on_start_task(started.append)
    viewer.on_stop_task(lambda: stopped.append(True))
    viewer.on_goal_moved(moved.append)
    viewer.set_goal([0.4, 0.2, 0.3])
    np.testing.assert_allclose(viewer.node("gizmo").position, [0.4, 0.2, 0.3])
    np.testing.assert_allclose(operator.goal, [0.4, 0.2, 0.3])
    viewer.request_start_task()
    viewer.request_stop_task()
    assert len(moved) == 1 and started[0].tolist() == [0.4, 0.2, 0.3] and stopped == [True]


def test_view_only_viewer_has_no_controls(ur5e, parts):
    v = Viewer(ur5e, *parts, port=free_port(), controls=False)
    v.start()
    try:
        with pytest.raises(KeyError):
            v.node("gizmo")
    finally:
        v.stop()


def app_with_viewer(port: int):
    db = small_database()
    return create_app(Settings(viewer_port=port), robot=db.robot, database=db)


def test_the_app_starts_and_stops_the_viewer_with_its_lifespan():
    port = free_port()
    app = app_with_viewer(port)
    with TestClient(app) as client:
        assert client.get("/health").json()["viewer_port"] == port
    assert port_is_free(port)


# --- the browser --------------------------------------------------------------------------


def _colourful(png: bytes) -> dict[str, int]:
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "colours": len(np.unique(img.reshape(-1, 3), axis=0)),
        "red": int(np.sum((r > g + 50) & (r > b + 50))),  # the person
        "blue": int(np.sum((b > r + 60) & (b > g + 20))),  # the UR's blue links
    }


@pytest.mark.browser
@pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason=f"{CHROMIUM} is absent: run `make browser-deps`")
def test_landing_page_and_viewer_render_in_headless_chromium():
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    app = app_with_viewer(free_port())
    with ServerThread(app) as srv:
        rt = app.state.runtime
        rt.world.replace((person(),))
        rt.state.set_path(
            [[0.4, -0.3, 0.3], [0.45, 0.0, 0.35]], start=[0.4, -0.3, 0.3], goal=[0.45, 0.0, 0.35]
        )
        with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
            ctx = p.chromium.launch_persistent_context(
                profile,
                executable_path=CHROMIUM,
                headless=True,
                args=CHROMIUM_FLAGS,
                viewport={"width": 900, "height": 600},
            )
            try:
                page = ctx.new_page()
                page.goto(f"{srv.url}/")
                page.wait_for_function(
                    "document.getElementById('conn').textContent === 'live'", timeout=15_000
                )
                page.wait_for_function("document.getElementById('world').textContent === '1'", timeout=5_000)
                assert page.locator("#path").text_content() == "2 waypoints (v1)"
                assert (
                    page.locator("#viewer-frame").get_attribute("src")
                    == f"http://127.0.0.1:{rt.viewer.port}/"
                )
                page.screenshot(path=ARTIFACTS / "landing.png")
                page.close()

                view = ctx.new_page()
                view.goto(f"http://127.0.0.1:{rt.viewer.port}/")
                canvas = view.locator("canvas").first
                canvas.wait_for(timeout=20_000)
                # Hide every overlay (GUI panel, notifications): only WebGL pixels are counted.
                view.add_style_tag(
                    content="body * { visibility: hidden !important } canvas { visibility: visible !important }"
                )
                deadline = time.monotonic() + 20
                while True:  # the first frames may still be blank while the scene streams in
                    png = canvas.screenshot(path=ARTIFACTS / "viewer.png")
                    stats = _colourful(png)
                    if (stats["red"] > 500 and stats["blue"] > 200) or time.monotonic() > deadline:
                        break
            finally:
                ctx.close()
    assert stats["colours"] > 50, f"the canvas is (nearly) one colour: {stats}"
    assert stats["red"] > 500 and stats["blue"] > 200, f"no person or no robot drawn: {stats}"
