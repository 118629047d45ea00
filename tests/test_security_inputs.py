"""What a request or a viewer client may make the service read or do (issue #13, part S1).

Promises: a request names a shipped scenario only, and nothing is opened for a name that is not
one (no file contents, no existence oracle, nothing unbounded); a task below the safety floor is
refused on every path (POST /tasks, the viewer's slider and start button) and the arm holds;
the viewer uses a slider or dropdown value only within the widget's range; ``/health`` shows no
filesystem path; a database rebuilt over the file a running service mapped changes nothing in
that service. Real uvicorn servers and real viser WebSocket clients, all on 127.0.0.1.
"""

from __future__ import annotations

import asyncio
import re
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import msgspec
import numpy as np
import pytest
import viser
import websockets
from fastapi.testclient import TestClient
from server_fixtures import make_app, small_database
from viser import _messages as viser_messages

import planner
import server as server_package
from benchmarks.harness import ServerThread, free_port
from planner import build_database, load_database, scenario_names
from server.api.schemas import ReplayRequest
from server.main import create_app
from server.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
GOAL = [0.45, 0.25, 0.25]
TOKEN = "s1-token"
# Names that are not shipped scenarios: absolute, relative and traversing paths, suffixes, devices.
NOT_SHIPPED = [
    "/etc/shadow",
    "/etc/passwd",
    "../../../../etc/passwd",
    "/dev/zero",
    sys.executable,  # a binary file
    "/tmp",  # a directory
    "/no/such/file.yaml",
    "paper-sim-1.yaml",
    "./paper-sim-1",
    "planner/scenarios/paper-sim-1",
    str(ROOT / "planner" / "scenarios" / "paper-sim-1.yaml"),
    "paper-sim-1\n",
    "PAPER-SIM-1",
    "",
]
# Request bodies whose name is a path: all must be the same answer (no existence oracle); no
# device that reads forever here, the old code would not return.
PATH_NAMES = ["/etc/shadow", "../../../../etc/passwd", sys.executable, "/tmp", "/no/such/file"]


@pytest.fixture(scope="module")
def server() -> Iterator[ServerThread]:
    with ServerThread(make_app(), timeout=60) as srv:
        yield srv


@pytest.fixture()
def http(server: ServerThread) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=30.0) as c:
        yield c
        c.delete("/replay")
        c.put("/obstacles", json={"obstacles": []})
        for task in c.get("/tasks").json():
            c.delete(f"/tasks/{task['id']}")


# --- scenarios by name only ------------------------------------------------------------------


def test_a_name_that_is_not_shipped_opens_nothing_and_lists_the_shipped_names():
    """load_shipped_scenario checks the name against the shipped list before any file is opened."""
    from planner import UnknownScenario, load_shipped_scenario

    opened: list[str] = []
    watching = threading.Event()

    def audit(event: str, args: tuple) -> None:
        if watching.is_set() and event == "open" and threading.current_thread() is threading.main_thread():
            opened.append(str(args[0]))

    sys.addaudithook(audit)
    for name in [*NOT_SHIPPED, 3, None]:
        watching.set()
        try:
            with pytest.raises(UnknownScenario) as info:
                load_shipped_scenario(name)  # type: ignore[arg-type]
        finally:
            watching.clear()
        assert opened == [], f"{name!r} opened {opened}"
        assert "paper-sim-1" in str(info.value) and "walk-past" in str(info.value)
        assert isinstance(info.value, planner.ScenarioError)  # an InvalidInput: the CLI's handling holds
    for name in scenario_names():
        assert load_shipped_scenario(name).name  # every shipped one loads


def test_the_service_reads_scenarios_by_name_only():
    """No module of the service (the command-line feed client aside) calls the path loader."""
    package = Path(server_package.__file__).resolve().parent
    callers = [
        str(p.relative_to(package))
        for p in sorted(package.rglob("*.py"))
        if "clients" not in p.parts and re.search(r"\bload_scenario\(", p.read_text())
    ]
    assert callers == []


def test_every_shipped_name_fits_the_replay_schema():
    for name in scenario_names():
        assert ReplayRequest(scenario=name).scenario == name


def test_replay_of_a_path_answers_the_same_422_whatever_the_file(http: httpx.Client):
    """No file contents, no difference between a secret, a binary, a directory and a missing file."""
    before = http.get("/replay").json()
    bodies = []
    for name in PATH_NAMES:
        r = http.post("/replay", json={"scenario": name})
        assert r.status_code == 422, (name, r.text)
        assert "root:" not in r.text
        bodies.append(r.json())
    assert all(b == bodies[0] for b in bodies), bodies
    assert "scenario" in bodies[0]["detail"]  # names the field
    assert http.get("/replay").json() == before  # nothing started
    assert http.get("/health").status_code == 200


def test_replay_of_an_unknown_name_is_a_404_listing_the_shipped_ones_and_the_replay_goes_on(
    http: httpx.Client,
):
    assert http.post("/replay", json={"scenario": "paper-sim-1", "rate_hz": 50}).status_code == 200
    for name in ["no-such-scenario", "passwd", "shadow", "zero"]:
        r = http.post("/replay", json={"scenario": name})
        assert r.status_code == 404, (name, r.text)
        body = r.json()
        assert body["error"] == "UnknownScenario"
        assert all(n in body["detail"] for n in scenario_names())
    status = http.get("/replay").json()
    assert status["scenario"] == "paper-sim-1" and status["running"]
    listed = [s["name"] for s in http.get("/scenarios").json()]
    assert listed == scenario_names()


# --- the safety floor --------------------------------------------------------------------------


def test_a_task_below_the_safety_floor_is_a_422_naming_it_and_the_arm_holds(
    server: ServerThread, http: httpx.Client
):
    rt = server.server.config.app.state.runtime
    q0 = rt.state.snapshot().q.copy()
    floor = 0.02  # the default floor (the paper's d_s)
    for below in (0.0, 0.005, 0.0199):
        r = http.post("/tasks", json={"goal": GOAL, "safety_distance": below})
        assert r.status_code == 422, (below, r.text)
        assert "floor" in r.json()["detail"] and f"{floor:g} m" in r.json()["detail"]
    assert http.get("/tasks").json() == [] and rt.tasks.active is None
    np.testing.assert_array_equal(rt.state.snapshot().q, q0)
    r = http.post("/tasks", json={"goal": GOAL, "safety_distance": floor})  # the floor itself is allowed
    assert r.status_code == 201, r.text


def test_a_configured_floor_reaches_post_tasks():
    with TestClient(make_app(min_safety_distance_m=0.04, safety_distance_m=0.05)) as client:
        r = client.post("/tasks", json={"goal": GOAL, "safety_distance": 0.03})
        assert r.status_code == 422 and "0.04 m" in r.json()["detail"], r.text
        assert client.get("/tasks").json() == []


def test_the_default_safety_distance_may_not_be_below_the_floor():
    with pytest.raises(ValueError, match="min_safety_distance_m"):
        Settings(safety_distance_m=0.01)
    with pytest.raises(ValueError, match="min_safety_distance_m"):
        Settings(safety_distance_m=0.04, min_safety_distance_m=0.05)
    assert Settings(safety_distance_m=0.01, min_safety_distance_m=0.01).safety_distance_m == 0.01


# --- the viewer: what a viser client sends -------------------------------------------------------


def _viser_client(
    server: viser.ViserServer, updates: list[tuple[str, dict[str, Any]]], port: int | None = None
) -> None:
    """Connect to viser as its browser client does (on ``port``, default viser's own), announce a
    camera, then send GUI updates."""
    port, known = port or server.get_port(), set(server.get_clients())

    def connected() -> bool:
        return bool(set(server.get_clients()) - known)

    async def run() -> None:
        protocol = websockets.Subprotocol(f"viser-v{viser.__version__}")
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[protocol], max_size=None) as ws:
            camera = viser_messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(1.0, -1.0, 1.0),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=480,
                image_width=640,
                look_at=(0.0, 0.0, 0.3),
                up_direction=(0.0, 0.0, 1.0),
            )
            await ws.send(msgspec.msgpack.encode(camera.as_serializable_dict()))
            deadline = time.monotonic() + 10
            while not connected() and time.monotonic() < deadline:  # viser registers the client on it
                await asyncio.sleep(0.02)
            for uuid, update in updates:
                msg = viser_messages.GuiUpdateMessage(uuid, update)
                await ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))
            await asyncio.sleep(0.3)  # let viser hand the updates to its callbacks before closing

    asyncio.run(run())


def _wait_for(predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.02)
    return predicate()


@pytest.fixture(scope="module")
def viewer_rt():
    db = small_database()
    app = create_app(Settings(viewer_port=free_port()), robot=db.robot, database=db)
    with TestClient(app):
        yield app.state.runtime


def _gui_handles(v: Any) -> list[Any]:
    """The viewer's viser input handles (buttons included), as viser looks them up by a message's uuid."""
    return list(v.server.gui._gui_input_handle_from_uuid.values())


def _refused(rt: Any, after: int) -> list[Any]:
    return [e for e in rt.state.snapshot().events if e.id > after and e.kind == "input_refused"]


def test_the_slider_starts_at_the_floor_and_a_client_value_below_it_is_refused(viewer_rt):
    rt, v = viewer_rt, viewer_rt.viewer
    slider = v.node("slider")
    assert slider.min == 0.02  # the default floor
    before = rt.operator.safety_distance_m
    last = rt.state.snapshot().events[-1].id if rt.state.snapshot().events else 0
    for bad in (0.0, 0.005, -1.0, 10.0, float("nan")):
        _viser_client(v.server, [(slider._impl.uuid, {"value": bad})], port=v.port)
        assert _wait_for(lambda after=last: len(_refused(rt, after)) >= 1), f"no event for {bad}"
        last = _refused(rt, last)[-1].id
        assert rt.operator.safety_distance_m == before
        assert _wait_for(lambda: slider.value == before)  # the slider is set back
    event = rt.state.snapshot().events[-1]
    assert "Safety distance" in event.message and "0.02" in event.message


def test_a_start_with_a_safety_distance_below_the_floor_is_refused_and_the_arm_holds(viewer_rt):
    rt, v = viewer_rt, viewer_rt.viewer
    q0 = rt.state.snapshot().q.copy()
    rt.operator.safety_distance_m = 0.01  # below the floor, as OperatorInputs allows
    try:
        v.set_goal(GOAL)
        v.request_start_task()
    finally:
        rt.operator.safety_distance_m = 0.02
    assert rt.tasks.active is None
    last = rt.state.snapshot().events[-1]
    assert last.kind == "task_error" and "floor" in last.message and "0.02 m" in last.message
    np.testing.assert_array_equal(rt.state.snapshot().q, q0)


def test_a_dropdown_value_that_is_not_an_option_loads_nothing(viewer_rt):
    rt, v = viewer_rt, viewer_rt.viewer
    picker = v.node("scenario")
    last = rt.state.snapshot().events[-1].id if rt.state.snapshot().events else 0
    bad = "../../../../etc/passwd"
    button = next(h for h in _gui_handles(v) if getattr(h, "label", None) == "Replay scenario")
    updates = [(picker._impl.uuid, {"value": bad}), (button._impl.uuid, {"value": True})]
    try:
        _viser_client(v.server, updates, port=v.port)
        assert _wait_for(lambda: len(_refused(rt, last)) >= 1)
        assert _wait_for(lambda: picker.value in scenario_names())  # set back to an option
        assert "paper-sim-1" in _refused(rt, last)[0].message  # says what is allowed
        # The click replays what the picker shows once it is set back, or nothing: never the bad value.
        assert rt.replay.status()["scenario"] in (None, *scenario_names())
        events = [e for e in rt.state.snapshot().events if e.id > last]
        assert all("passwd" not in e.message for e in events if e.kind != "input_refused")
    finally:
        v.request_stop_replay()
    world = rt.world.snapshot()
    last = rt.state.snapshot().events[-1].id
    for name in (bad, "/no/such/file", "paper-sim-1.yaml"):  # no device: the old code read it
        v.request_replay(name)  # what the button does with the picker's value
    assert [e.kind for e in rt.state.snapshot().events if e.id > last] == ["input_refused"] * 3
    assert not rt.replay.running and rt.world.snapshot().version == world.version


# --- /health and the database file ---------------------------------------------------------------


@pytest.fixture(scope="module")
def coarse_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("db") / "ur5e-coarse.hpdb"
    build_database("ur5e", step_deg=15.0).save(path)
    return path


@pytest.mark.parametrize("token", [None, TOKEN])
def test_health_shows_no_filesystem_path(coarse_file: Path, token: str | None):
    db = load_database(coarse_file, step_deg=15.0)
    app = create_app(Settings(token=token), robot=db.robot, database=db, start_viewer=False)
    headers = {"Authorization": f"Bearer {TOKEN}"} if token else {}
    with ServerThread(app, timeout=60) as srv:
        r = httpx.get(f"{srv.url}/health", headers=headers, timeout=10)
    assert r.status_code == 200
    text = r.text
    assert (
        str(coarse_file) not in text and coarse_file.name not in text and str(coarse_file.parent) not in text
    )
    assert not re.search(r'"/[^"]*/', text), text  # no absolute path of any kind
    assert r.json()["database"]["configurations"] == db.header.configurations


def test_a_rebuild_over_the_mapped_file_changes_nothing_in_the_loaded_database(tmp_path: Path):
    path = tmp_path / "db.hpdb"
    build_database("ur5e", step_deg=15.0).save(path)
    db = load_database(path, step_deg=15.0, warm_up=False)
    configs, psi = np.array(db.configs), np.array(db.psi)
    target = db.robot.home_q
    from planner import tool_position

    position = tool_position(db.robot, target)[0]
    answer = db.query(position)
    index, error = np.array(answer.index), np.array(answer.error)
    assert index.size > 0
    other = build_database("ur5e", step_deg=15.0, cell=0.03)  # another file at the same path
    other.save(path)
    assert load_database(path, warm_up=False).header.cell_m == 0.03  # the file was replaced
    np.testing.assert_array_equal(db.configs, configs)
    np.testing.assert_array_equal(db.psi, psi)
    again = db.query(position)
    np.testing.assert_array_equal(again.index, index)
    np.testing.assert_array_equal(again.error, error)
    assert db.header.cell_m == 0.01


def test_a_client_that_bypasses_the_viewer_port_is_closed_and_its_clicks_do_nothing(viewer_rt):
    """viser's own port is on loopback but reachable by any local process: only the gate's clients act."""
    rt, v = viewer_rt, viewer_rt.viewer
    start = next(h for h in _gui_handles(v) if getattr(h, "label", "") == "Start task")
    slider = v.node("slider")
    tasks_before, value_before = len(rt.tasks.list()), rt.operator.safety_distance_m
    last = rt.state.snapshot().events[-1].id if rt.state.snapshot().events else 0
    with pytest.raises(websockets.exceptions.ConnectionClosed) as closed:
        _viser_client(v.server, [(slider._impl.uuid, {"value": 0.045}), (start._impl.uuid, {"value": True})])
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    assert len(rt.tasks.list()) == tasks_before and rt.operator.safety_distance_m == value_before
    assert _wait_for(lambda: slider.value == value_before)
    _viser_client(v.server, [(slider._impl.uuid, {"value": 0.045})], port=v.port)  # through the gate
    assert _wait_for(lambda: rt.operator.safety_distance_m == 0.045)
    assert not [e for e in _refused(rt, last) if "0.045" in e.message and "Safety" not in e.message]
    rt.operator.safety_distance_m = value_before
