"""server/clients/client.py against a REAL uvicorn server: every method, the errors, the token on REST and WebSockets."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
from server_fixtures import HOME_Q, PAPER_START_Q, make_app

from benchmarks.harness import ServerThread, free_port
from server.clients.client import ClientError, HybridPlannerClient

GOAL = [0.45, 0.25, 0.25]
BOX = {"id": "box", "kind": "box", "position": [0.45, 0.25, 0.4], "size": [0.3, 0.1, 0.1]}  # paper-sim-1
PERSON = {
    "id": "person",
    "kind": "capsule",
    "position": [0.6, -0.3, 0.3],
    "radius": 0.08,
    "length": 0.5,
    "role": "person",
}
TOKEN = "client-test-token"


@pytest.fixture(scope="module")
def service():
    with ServerThread(make_app()) as s, HybridPlannerClient(s.url) as c:
        yield s, c


@pytest.fixture(scope="module")
def guarded():
    with ServerThread(make_app(token=TOKEN)) as s:
        yield s


def wait_for(c: HybridPlannerClient, task_id: str, states: tuple[str, ...], timeout: float = 20.0) -> dict:
    deadline = time.monotonic() + timeout
    while (task := c.task(task_id))["state"] not in states and time.monotonic() < deadline:
        time.sleep(0.05)
    return dict(task)


def test_robot_health_fk_and_stats(service):
    _, c = service
    robot = c.robot()
    assert robot["name"] == "ur5e" and len(robot["joints"]) == 6
    np.testing.assert_allclose(robot["home_q"], HOME_Q)
    assert robot["grid"]["shape"] == [115, 115, 66] and robot["grid"]["cell"] == 0.02  # the whole workspace
    health = c.health()
    assert health["status"] == "ok" and health["robot"] == "ur5e" and health["viewer_port"] is None
    fk = c.fk(robot["home_q"])
    assert len(fk["tool_position"]) == 3 and len(fk["tool_orientation"]) == 4
    assert fk["frames"]["base_link"]["position"] == [0.0, 0.0, 0.0]
    stats = c.stats()
    assert stats["ticks"] >= 0 and "period_ms" in stats


def test_obstacles_put_list_and_remove(service):
    _, c = service
    before = c.obstacles()["version"]
    world = c.put_obstacles([PERSON, BOX])
    assert world["version"] == before + 1 and [o["id"] for o in world["obstacles"]] == ["person", "box"]
    assert c.obstacles()["obstacles"][0]["role"] == "person"
    world = c.remove_obstacle("box")
    assert [o["id"] for o in world["obstacles"]] == ["person"] and world["version"] == before + 2
    with pytest.raises(ClientError) as err:
        c.remove_obstacle("box")
    assert err.value.status == 404 and err.value.error == "UnknownObstacle" and "person" in err.value.detail
    c.put_obstacles([])


def test_path_reconfigure_and_plan(service):
    _, c = service
    path = c.path([0.45, 0.05, 0.4], GOAL, obstacles=[BOX])
    assert path["waypoints"][0] == [0.45, 0.05, 0.4] and path["waypoints"][-1] == GOAL
    assert path["world_version"] is None and path["length_m"] > 0
    r = c.reconfigure(GOAL, PAPER_START_Q, obstacles=[BOX], refine=False, transition_check=False)
    assert len(r["q"]) == 6 and r["position_error"] < 0.01 and not r["refined"]
    assert set(r["joint_change"]) == {"rmse_rad", "mean_abs_rad"} and r["rank"] is not None
    plan = c.plan(GOAL, q_start=PAPER_START_Q, obstacles=[BOX], max_samples=20)
    assert plan["reached_goal"] and plan["events"][-1]["kind"] == "goal_reached"
    np.testing.assert_allclose(plan["q"][0], PAPER_START_Q)


def test_errors_carry_the_status_and_the_error_name(service):
    _, c = service
    with pytest.raises(ClientError) as err:
        c.reconfigure([2.0, 0.0, 0.3], PAPER_START_Q)
    assert err.value.status == 422 and err.value.error == "UnreachableTarget"
    assert "out of reach" in str(err.value.detail)
    with pytest.raises(ClientError) as err:
        c.path([0.4, 0.1, 0.3], [0.4, 0.1, 0.3], safety_distance=-1.0)
    assert err.value.status == 422 and err.value.error == "ValidationError"
    assert "safety_distance" in str(err.value.detail)  # the one-line summary names the field
    with HybridPlannerClient(f"http://127.0.0.1:{free_port()}") as nowhere, pytest.raises(ClientError) as err:
        nowhere.health()
    assert err.value.status == 0 and "cannot reach" in str(err.value.detail)


def test_task_start_watch_and_stop(service):
    _, c = service
    task = c.start_task([0.45, 0.45, 0.3], q_start=PAPER_START_Q, max_tool_speed=0.02)
    assert task["state"] in ("running", "holding") and task["q_start"] == pytest.approx(PAPER_START_Q)
    with pytest.raises(ClientError) as err:
        c.start_task(GOAL)
    assert err.value.status == 409 and err.value.error == "TaskConflict"

    async def watch() -> list[dict]:
        out = []
        async for state in c.stream_state():
            out.append(dict(state))
            if len(out) == 3:
                break
        return out

    states = asyncio.run(watch())
    assert states[0]["task"]["id"] == task["id"] and "path" in states[0]  # the first frame has the path
    assert [s["seq"] for s in states] == sorted(s["seq"] for s in states) and len(states[-1]["q"]) == 6
    assert task["id"] in [t["id"] for t in c.tasks()]
    stopped = c.stop_task(task["id"])
    assert stopped["state"] == "stopped" and stopped["events"][-1]["kind"] == "stopped"
    assert set(stopped["events"][-1]) >= {"id", "kind", "t", "message", "detail", "step", "time_ms", "data"}
    assert c.task(task["id"])["state"] == "stopped"


def test_scenarios_and_replay(service):
    _, c = service
    names = {s["name"]: s for s in c.scenarios()}
    assert names["paper-sim-1"]["obstacles"] == ["box"]
    status = c.replay("paper-sim-1", rate_hz=100)
    assert status["running"] and status["scenario"] == "paper-sim-1"
    deadline = time.monotonic() + 10
    while [o["id"] for o in c.obstacles()["obstacles"]] != ["box"] and time.monotonic() < deadline:
        time.sleep(0.02)
    assert [o["id"] for o in c.obstacles()["obstacles"]] == ["box"]
    assert not c.stop_replay()["running"]
    with pytest.raises(ClientError) as err:
        c.replay("no-such-scenario")
    assert err.value.status == 404 and err.value.error == "UnknownScenario"
    c.put_obstacles([])


def test_feed_sender_acks_and_errors(service):
    _, c = service

    async def run() -> tuple[dict, dict, dict, int, int]:
        async with c.feed() as feed:
            ack = await feed.send_wait({"stamp": 1.0, "obstacles": [PERSON]})
            bad = await feed.send_wait({"stamp": 2.0, "obstacles": [{**PERSON, "radius": -1}]})
            old = await feed.send_wait({"stamp": 0.5, "upsert": [BOX]})  # the stamp went backwards
            for k in range(20):
                await feed.send(
                    {"stamp": 3.0 + k, "upsert": [{**BOX, "position": [0.45, 0.25, 0.4 + k / 1000]}]}
                )
            assert await feed.drain(timeout=10)
            return dict(ack), dict(bad), dict(old), feed.sent, feed.answered

    ack, bad, old, sent, answered = asyncio.run(run())
    assert ack["stamp"] == 1.0 and 1.0 in ack["stamps"] and ack["version"] >= 1
    assert bad["error"] == "ValidationError" and bad["stamp"] == 2.0 and "radius" in bad["detail"]
    assert "error" in old and old["stamp"] == 0.5
    assert sent == answered == 23
    world = c.obstacles()
    assert [o["id"] for o in world["obstacles"]] == ["person", "box"] and world["stamp"] == 22.0
    assert world["obstacles"][1]["position"] == pytest.approx([0.45, 0.25, 0.419])
    c.put_obstacles([])


def test_feed_sender_reports_a_connection_the_service_closed(service):
    _, c = service

    async def run() -> ClientError:
        async with c.feed() as feed:
            await feed.send({"stamp": 1.0, "obstacles": [], "pad": "x" * (2 << 20)})  # over max_body_bytes
            with pytest.raises(ClientError) as err:
                await feed.answer(timeout=10)
            with pytest.raises(ClientError):
                await feed.send({"stamp": 2.0, "obstacles": []})
            return err.value

    closed = asyncio.run(run())
    assert closed.status == 0 and closed.error == "ConnectionClosed" and "1009" in closed.detail


def test_the_token_on_rest_and_websockets(guarded):
    s = guarded
    with HybridPlannerClient(s.url) as anonymous, HybridPlannerClient(s.url, token=TOKEN) as c:
        assert anonymous.health()["status"] == "ok"  # reads need no token
        with pytest.raises(ClientError) as err:
            anonymous.put_obstacles([PERSON])
        assert err.value.status == 401 and err.value.error == "Unauthorized"
        assert [o["id"] for o in c.put_obstacles([PERSON])["obstacles"]] == ["person"]

        async def first_state(client: HybridPlannerClient) -> dict:
            async for state in client.stream_state():
                return dict(state)
            raise AssertionError("the stream ended")

        async def feed_once(client: HybridPlannerClient) -> dict:
            async with client.feed() as feed:
                return dict(await feed.send_wait({"stamp": 1.0, "obstacles": []}))

        for attempt in (first_state, feed_once):
            with pytest.raises(ClientError) as err:
                asyncio.run(attempt(anonymous))
            assert err.value.status == 403
        assert len(asyncio.run(first_state(c))["q"]) == 6
        assert asyncio.run(feed_once(c))["version"] == c.obstacles()["version"]
        assert c.obstacles()["obstacles"] == []
