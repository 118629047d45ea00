"""server.viewer.scene: viser starts on a free port, draws robot, obstacles, path and ghosts, stops and frees
the port; and a headless-Chromium check that the landing page and the viewer really render."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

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
from server.viewer import legend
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


def _launch(playwright: Any, profile: str, width: int, height: int) -> Any:
    """Headless Chromium (/usr/bin/chromium) with a fresh ``profile`` folder and a ``width`` × ``height`` [px] viewport."""
    return playwright.chromium.launch_persistent_context(
        profile,
        executable_path=CHROMIUM,
        headless=True,
        args=CHROMIUM_FLAGS,
        viewport={"width": width, "height": height},
    )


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
            ctx = _launch(p, profile, 900, 600)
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


# --- reading the viewer: clearance warning, legend, camera, panel ---------------------------


def test_too_close_is_strictly_below_the_safety_distance():
    assert legend.too_close(0.019, 0.02) and legend.too_close(-0.079, 0.02)
    assert not legend.too_close(0.02, 0.02) and not legend.too_close(0.5, 0.02)
    assert not legend.too_close(None, 0.02) and not legend.too_close(float("inf"), 0.02)
    assert legend.capsule_rgb(0.01, 0.02) == legend.CAPSULE_WARN_RGB != legend.CAPSULE_RGB
    assert legend.capsule_rgb(0.03, 0.02) == legend.CAPSULE_RGB


def _capsule_colours(viewer) -> set[tuple[int, int, int]]:
    return {tuple(int(c) for c in shape.color) for shape in viewer.node("/robot/collision/shapes")}


def test_capsules_and_clearance_turn_red_below_the_safety_distance(viewer, parts):
    _, state, operator = parts  # safety distance 0.02 m
    capsules = viewer.node("/robot/collision")
    state.set_timings(clearance_m=0.05)
    viewer.refresh()
    assert _capsule_colours(viewer) == {legend.CAPSULE_RGB} and not any(c.visible for c in capsules)
    assert legend.WARN_HEX not in viewer.node("status").content and "5.0 cm" in viewer.node("status").content
    state.set_timings(clearance_m=-0.079)  # the arm is inside someone's margin
    viewer.refresh()
    assert viewer.capsule_colour == legend.CAPSULE_WARN_RGB
    assert _capsule_colours(viewer) == {legend.CAPSULE_WARN_RGB}
    assert all(c.visible for c in capsules), "red capsules hidden behind the checkbox"
    assert legend.WARN_HEX in viewer.node("status").content and "-7.9 cm" in viewer.node("status").content
    viewer.show_collision = False  # unticking the box does not hide a warning
    assert all(c.visible for c in capsules)
    state.set_timings(clearance_m=0.03)
    viewer.refresh()
    assert _capsule_colours(viewer) == {legend.CAPSULE_RGB} and not any(c.visible for c in capsules)
    assert legend.WARN_HEX not in viewer.node("status").content
    operator.safety_distance_m = 0.05  # the slider raised above the clearance: red again
    viewer.refresh()
    assert viewer.capsule_colour == legend.CAPSULE_WARN_RGB


def test_the_panel_has_a_legend_of_every_colour(viewer):
    text = viewer.node("legend").content
    for what in ("person", "object", "path", "target", "safety"):
        assert what in text
    for rgb in (
        legend.PERSON_RGB,
        legend.OBSTACLE_RGB,
        legend.PATH_RGB,
        legend.TARGET_RGB,
        legend.CAPSULE_RGB,
    ):
        assert legend.hex_colour(rgb) in text


def _robot_box(with_robot: np.ndarray, without: np.ndarray) -> tuple[int, int, int, int] | None:
    """Bounding box (x0, y0, x1, y1) [px] of the pixels the robot changes (shadows and blending: < 60 levels)."""
    diff = np.abs(with_robot.astype(int) - without.astype(int)).max(axis=2)
    ys, xs = np.nonzero(diff > 60)
    if len(xs) < 200:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


def _rgb(png: bytes) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    return np.asarray(Image.open(BytesIO(png)).convert("RGB"))


@pytest.mark.browser
@pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason=f"{CHROMIUM} is absent: run `make browser-deps`")
def test_the_arm_fills_the_view_at_1280x800_and_the_panel_covers_none_of_it():
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    app = app_with_viewer(free_port())
    with ServerThread(app) as srv:
        rt = app.state.runtime
        rt.world.replace((person(), make_obstacle("box", "box", [0.45, 0.25, 0.4], size=[0.3, 0.1, 0.1])))
        with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
            ctx = _launch(p, profile, 1280, 800)
            try:
                # The landing page at another host name: the iframe follows the page's host.
                page = ctx.new_page()
                page.goto(f"http://localhost:{srv.port}/?viewer_port={rt.viewer.port}")
                page.wait_for_function("document.getElementById('viewer-frame').src !== ''", timeout=15_000)
                assert (
                    page.locator("#viewer-frame").get_attribute("src")
                    == f"http://localhost:{rt.viewer.port}/"
                )
                page.close()

                view = ctx.new_page()
                view.goto(f"http://127.0.0.1:{rt.viewer.port}/")
                canvas = view.locator("canvas").first
                canvas.wait_for(timeout=20_000)
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline:  # the scene streams in and fades in
                    stats = _colourful(canvas.screenshot())
                    if stats["red"] > 500 and stats["blue"] > 200:
                        break
                    time.sleep(0.5)
                box = None
                while box is None and time.monotonic() < deadline:
                    time.sleep(1.0)
                    robot = rt.viewer.node("/robot")
                    shown = _rgb(view.screenshot(path=ARTIFACTS / "viewer-1280x800.png"))
                    robot.visible = False
                    time.sleep(1.0)
                    hidden = _rgb(view.screenshot())
                    robot.visible = True
                    box = _robot_box(shown, hidden)
                canvas_box = canvas.bounding_box()
                panel = view.get_by_text("Start task").bounding_box()
                cameras = [c.camera.position for c in rt.viewer.server.get_clients().values()]
            finally:
                ctx.close()
    assert box is not None, "the robot is not visible in the viewer"
    x0, y0, x1, y1 = box
    assert (y1 - y0) / 800 >= 0.3, f"the arm is {y1 - y0} px tall in 800 px: the camera is too far ({box})"
    assert canvas_box is not None and panel is not None
    right = canvas_box["x"] + canvas_box["width"]
    assert right <= panel["x"], f"the panel ({panel}) lies over the canvas ({canvas_box})"
    assert canvas_box["x"] <= x0 and x1 <= right, "the arm is drawn where the panel is"
    assert any(np.allclose(c, legend.CAMERA_POSITION, atol=0.05) for c in cameras), cameras
