"""Online tasks (/tasks), scenario replay (/replay, /scenarios) and /stats through TestClient, plus the task
controller in a hand-stepped control loop (watchdog hold and resync, a failing planner)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from server_fixtures import PAPER_START_Q, make_client, small_database

from planner import HybridPlanner, make_obstacle, tool_position
from server.live.control import ControlLoop
from server.live.driver import SimulatedArm
from server.live.state import OperatorInputs, RobotState
from server.live.tasks import TaskManager
from server.live.world import World

GOAL = [0.45, 0.25, 0.25]
BOX = {"id": "box", "kind": "box", "position": [0.45, 0.25, 0.4], "size": [0.3, 0.1, 0.1]}  # paper-sim-1


@pytest.fixture()
def client():
    with make_client() as c:
        yield c


def wait_for(client, task_id: str, states: tuple[str, ...], timeout: float = 15.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/tasks/{task_id}").json()
        if body["state"] in states or time.monotonic() > deadline:
            return body
        time.sleep(0.05)


def test_task_reaches_the_goal_around_the_box_and_publishes_its_state(client, ur5e):
    client.put("/obstacles", json={"obstacles": [BOX]})
    r = client.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q})
    assert r.status_code == 201, r.text
    task = r.json()
    assert r.headers["location"] == f"/tasks/{task['id']}"
    assert task["state"] == "running" and task["q_start"] == PAPER_START_Q
    assert task["safety_distance_m"] == 0.02 and task["events"][0]["kind"] == "started"
    done = wait_for(client, task["id"], ("done", "failed"))
    assert done["state"] == "done", done
    assert done["progress"] == 1.0 and done["distance_to_goal_m"] < 0.011
    assert done["counts"]["replan"] >= 1 and done["counts"]["reconfigure"] >= 1
    assert done["astar_ms"]["count"] >= 1 and done["omrm_ms"]["count"] >= 1
    assert done["path"][-1] == GOAL and done["min_clearance_m"] > 0
    rt = client.app.state.runtime
    time.sleep(0.1)  # the arm finishes its last commanded step
    arm = rt.driver.read()
    assert np.linalg.norm(tool_position(ur5e, arm)[0] - GOAL) < 0.011
    s = rt.state.snapshot()
    assert (s.task_id, s.task_state, s.progress) == (task["id"], "done", 1.0)
    assert s.path is not None and s.path.tolist() == done["path"] and s.astar_ms is not None
    flashes = [e for e in s.events if e.kind == "reconfigure"]
    assert flashes and {"q_old", "q_new"} <= set(flashes[0].data)  # the viewer's ghost
    with client.websocket_connect("/ws/state") as ws:
        msg = ws.receive_json()
    assert (
        msg["task"]["id"] == task["id"] and msg["task"]["state"] == "done" and msg["task"]["progress"] == 1.0
    )
    assert msg["path"] == done["path"]
    assert [t["id"] for t in client.get("/tasks").json()] == [task["id"]]


def test_one_task_at_a_time_and_stop_holds_the_arm(client):
    slow = {"goal": [0.45, 0.45, 0.3], "q_start": PAPER_START_Q, "max_tool_speed": 0.02}
    first = client.post("/tasks", json=slow).json()
    r = client.post("/tasks", json={"goal": GOAL})
    assert r.status_code == 409 and r.json()["error"] == "TaskConflict" and first["id"] in r.json()["detail"]
    time.sleep(0.2)
    stopped = client.delete(f"/tasks/{first['id']}")
    assert stopped.status_code == 200 and stopped.json()["state"] == "stopped"
    assert stopped.json()["events"][-1]["kind"] == "stopped"
    rt = client.app.state.runtime
    q = rt.driver.read()
    time.sleep(0.15)
    np.testing.assert_allclose(rt.driver.read(), q, atol=1e-12)  # holds where it stopped
    assert not np.allclose(q, PAPER_START_Q)  # it had moved
    assert client.delete(f"/tasks/{first['id']}").json()["state"] == "stopped"  # idempotent
    second = client.post("/tasks", json={"goal": GOAL})
    assert second.status_code == 201
    np.testing.assert_allclose(second.json()["q_start"], q, atol=0.02)  # from where the arm is
    client.delete(f"/tasks/{second.json()['id']}")


def test_unknown_task_is_404(client):
    for r in (client.get("/tasks/nope"), client.delete("/tasks/nope")):
        assert r.status_code == 404 and r.json()["error"] == "UnknownTask"
        assert "nope" in r.json()["detail"]


@pytest.mark.parametrize(
    ("body", "status", "error"),
    [
        ({"goal": [0.4, 0.2]}, 422, "ValidationError"),
        ({"goal": [0.4, 0.2, 0.3, 0.1]}, 422, "ValidationError"),
        ({"goal": GOAL, "q_start": PAPER_START_Q[:5]}, 422, "ValidationError"),
        ({"goal": GOAL, "safety_distance": 0.8}, 422, "ValidationError"),
        ({"goal": GOAL, "max_tool_speed": 0}, 422, "ValidationError"),
        ({"goal": GOAL, "q_start": [7.0, *PAPER_START_Q[1:]]}, 422, "InvalidInput"),
        ({"goal": [1.5, 0.0, 0.3]}, 422, "OutsideWorkspace"),
        ({"goal": [0.45, 0.25, 0.42]}, 422, "InObstacle"),  # inside the inflated box
        ({"goal": [0.0, 0.0, 0.95], "q_start": PAPER_START_Q}, 422, "UnreachableTarget"),
        ({"goal": GOAL, "q_start": PAPER_START_Q, "extra": 1}, 422, "ValidationError"),
    ],
)
def test_task_request_errors(client, body, status, error):
    client.put("/obstacles", json={"obstacles": [BOX]})
    r = client.post("/tasks", json=body)
    assert r.status_code == status and r.json()["error"] == error, r.text
    assert client.app.state.runtime.tasks.active is None


def test_task_errors_nan_and_start_in_collision(client):
    nan = '{"goal": [0.45, NaN, 0.25]}'
    r = client.post("/tasks", content=nan, headers={"content-type": "application/json"})
    assert r.status_code == 422
    near = {"id": "person", "kind": "capsule", "position": [0.42, 0.1, 0.3], "radius": 0.1, "length": 0.3}
    client.put("/obstacles", json={"obstacles": [near]})
    r = client.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q})
    assert r.status_code == 409 and r.json()["error"] == "StartInCollision"
    assert client.app.state.runtime.tasks.active is None


def test_tasks_need_the_token_when_one_is_set():
    with make_client(token="t0k") as c:
        assert c.post("/tasks", json={"goal": GOAL}).status_code == 401
        r = c.post("/tasks", json={"goal": GOAL}, headers={"Authorization": "Bearer t0k"})
        assert r.status_code == 201
        assert c.delete(f"/tasks/{r.json()['id']}").status_code == 401
        assert c.get(f"/tasks/{r.json()['id']}").status_code == 200  # reading needs none
        c.delete(f"/tasks/{r.json()['id']}", headers={"Authorization": "Bearer t0k"})


def test_the_operators_safety_distance_goes_into_the_next_task(client):
    rt = client.app.state.runtime
    rt.operator.safety_distance_m = 0.05  # what the viewer's slider does
    a = client.post("/tasks", json={"goal": GOAL}).json()
    assert a["safety_distance_m"] == 0.05
    client.delete(f"/tasks/{a['id']}")
    b = client.post("/tasks", json={"goal": GOAL, "safety_distance": 0.03}).json()
    assert b["safety_distance_m"] == 0.03
    client.delete(f"/tasks/{b['id']}")


# --- replay and stats ----------------------------------------------------------------------


def test_scenarios_and_server_side_replay(client):
    listed = {s["name"]: s for s in client.get("/scenarios").json()}
    assert listed["paper-sim-1"]["goal"] == GOAL and listed["paper-sim-1"]["obstacles"] == ["box"]
    r = client.post("/replay", json={"scenario": "paper-sim-1", "rate_hz": 200})
    assert r.status_code == 200 and r.json()["running"] and r.json()["scenario"] == "paper-sim-1"
    time.sleep(0.3)
    world = client.get("/obstacles").json()
    assert [o["id"] for o in world["obstacles"]] == ["box"] and world["feed_age_s"] < 0.1
    assert world["obstacles"][0]["position"] == [0.45, 0.25, 0.4]
    status = client.get("/replay").json()
    assert status["running"] and status["frames"] >= 20 and status["world_version"] >= world["version"]
    stopped = client.delete("/replay").json()
    assert not stopped["running"]
    r = client.post("/replay", json={"scenario": "no-such-scenario"})
    assert (
        r.status_code == 404
        and r.json()["error"] == "UnknownScenario"
        and "paper-sim-1" in r.json()["detail"]
    )


def test_stats_report_the_decision_latency_of_a_task_under_a_feed(client):
    client.post("/replay", json={"scenario": "paper-sim-1", "rate_hz": 100})
    time.sleep(0.1)
    task = client.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q}).json()
    done = wait_for(client, task["id"], ("done", "failed"))
    assert done["state"] == "done", done
    stats = client.get("/stats").json()
    client.delete("/replay")
    assert stats["decisions"] >= 20 and stats["ticks"] > stats["decisions"] / 2
    assert 0 < stats["decision_ms"]["p50"] <= stats["decision_ms"]["p99"] <= stats["decision_ms"]["max"]
    assert stats["decision_ms"]["p50"] < 50  # world-driven ticks: no waiting for the next period


# --- the controller in a hand-stepped loop --------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t

    def monotonic(self) -> float:
        return self.t


def hand_stepped(ur5e, monkeypatch):
    """A task manager on a control loop that only ticks when the test says, all on one fake clock."""
    clock = Clock()
    monkeypatch.setattr("server.live.world.time", clock)  # feed stamps on the same clock
    world, state = World(), RobotState(ur5e, PAPER_START_Q)
    arm = SimulatedArm(ur5e, PAPER_START_Q, clock=clock)
    loop = ControlLoop(arm, state, world, rate_hz=50, stale_after_s=0.2)
    tasks = TaskManager(HybridPlanner(ur5e, small_database()), loop, arm, state, world, OperatorInputs(0.02))
    return clock, world, state, arm, loop, tasks


PERSON_AWAY = (make_obstacle("person", "capsule", [0.0, 0.55, 0.5], radius=0.1, length=0.4),)


def tick(clock, world, loop, *, feed: bool = True, dt: float = 0.02) -> None:
    clock.t += dt
    if feed:
        world.replace(PERSON_AWAY, feed_stamp=clock.t)
    loop.step(now=clock.t)


def test_a_stale_feed_holds_the_task_and_fresh_frames_resume_it_from_the_measured_arm(ur5e, monkeypatch):
    clock, world, state, arm, loop, tasks = hand_stepped(ur5e, monkeypatch)
    world.replace(PERSON_AWAY, feed_stamp=clock.t)
    task = tasks.start([0.45, 0.35, 0.3])
    for _ in range(5):
        tick(clock, world, loop)
    assert task.state == "running" and not np.allclose(arm.read(), PAPER_START_Q)
    tick(clock, world, loop, feed=False, dt=0.19)
    assert not loop.feed_stale  # 0.19 s old: still fresh
    tick(clock, world, loop, feed=False, dt=0.02)  # 0.21 s > stale_after: at the first tick after it
    assert loop.feed_stale and task.state == "holding" and "silent" in (task.reason or "")
    assert task.counts["feed_stale"] == 1 and state.snapshot().task_state == "holding"
    assert [e.kind for e in state.snapshot().events][-1] == "feed_stale"
    q_halted = arm.read()
    for _ in range(10):  # still stale: the controller is not stepped and the arm holds
        tick(clock, world, loop, feed=False)
    np.testing.assert_allclose(arm.read(), q_halted)
    assert task.state == "holding"
    tick(clock, world, loop)  # fresh data
    assert not loop.feed_stale and task.state == "running" and task.counts["resync"] == 1
    for _ in range(400):
        if task.state != "running":
            break
        tick(clock, world, loop)
    assert task.state == "done", task.public()["events"][-3:]


def test_a_failing_planner_fails_the_task_and_frees_the_arm(ur5e, monkeypatch):
    clock, _, state, _, loop, tasks = hand_stepped(ur5e, monkeypatch)
    task = tasks.start([0.45, 0.35, 0.3])

    def broken(*args, **kwargs):
        raise RuntimeError("planner exploded")

    monkeypatch.setattr(tasks.planner, "session", broken)
    loop.step(now=clock.t)
    assert task.state == "failed" and "planner exploded" in (task.reason or "")
    assert loop.controller is None and state.snapshot().task_state == "failed"
    assert tasks.active is None


def test_adaptive_mode_and_obstacle_roles(client):
    table = {**BOX, "role": "object"}
    assert client.put("/obstacles", json={"obstacles": [table]}).json()["obstacles"][0]["role"] == "object"
    bad = client.put("/obstacles", json={"obstacles": [{**BOX, "role": "robot"}]})
    assert bad.status_code == 422
    r = client.post("/tasks", json={"goal": GOAL, "q_start": PAPER_START_Q, "mode": "adaptive"})
    assert (
        r.status_code == 201
        and r.json()["mode"] == "adaptive"
        and "adaptive mode" in r.json()["events"][0]["detail"]
    )
    done = wait_for(client, r.json()["id"], ("done", "failed"))
    assert done["state"] == "done", done["events"][-3:]
    assert client.post("/tasks", json={"goal": GOAL, "mode": "turbo"}).status_code == 422
