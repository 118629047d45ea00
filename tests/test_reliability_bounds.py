"""Every per-client, per-frame and per-task structure of the service has a bound, asserted here.

The audit (RELIABILITY.md, "Memory"): the control loop's statistics windows, the state's event
ring, a task's events and planning times, the kept tasks, the cache of request obstacles, the
world's obstacle count, and the connections of clients that left. The soak
(``hybrid-planner bench reliability --soak MINUTES``) measures what these bounds add up to.
"""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest
import websockets.sync.client
from server_fixtures import PAPER_START_Q, make_app, make_client, small_database

from benchmarks.harness import ServerThread
from planner import HybridOptions
from server.live import request_obstacles as planning
from server.live import tasks
from server.live.control import STATS_WINDOW, ControlLoop
from server.live.driver import SimulatedArm
from server.live.state import RobotState
from server.live.world import MAX_WORLD_OBSTACLES, World


def box(i: int) -> dict:
    return {"id": f"b{i}", "kind": "box", "position": [0.45, 0.25, 0.4 + 1e-4 * i], "size": [0.3, 0.1, 0.1]}


def test_the_control_loops_statistics_keep_a_bounded_window() -> None:
    robot = small_database().robot
    state, world = RobotState(robot), World()
    loop = ControlLoop(SimulatedArm(robot, state.snapshot().q), state, world, rate_hz=50.0, stale_after_s=0.2)

    class Idle:
        def tick(self, now: float, q: np.ndarray, snap: object) -> np.ndarray:
            return q

    loop.set_controller(Idle())
    for k in range(STATS_WINDOW + 500):
        world.upsert(())  # a new version every tick: one decision each
        loop.step(now=1000.0 + 0.02 * k)
    s = loop.stats()
    assert s["ticks"] == STATS_WINDOW + 500
    assert len(loop._tick_ms) == len(loop._tick_cpu_ms) == len(loop._period_ms) == STATS_WINDOW
    assert len(loop.decisions) == s["decisions"] == STATS_WINDOW


def test_the_state_event_ring_and_a_tasks_events_and_timings_are_capped() -> None:
    robot = small_database().robot
    state = RobotState(robot, max_events=64)
    for k in range(1000):
        state.record("test", f"event {k}")
    events = state.snapshot().events
    assert len(events) == 64 and events[-1].message == "event 999"

    task = tasks.Task(np.zeros(3), np.zeros(6), HybridOptions(), np.zeros(3))
    for k in range(3 * tasks.MAX_TASK_EVENTS):
        task.add_event("step", f"{k}")
    assert len(task.events) == tasks.MAX_TASK_EVENTS
    assert task.counts["step"] == 3 * tasks.MAX_TASK_EVENTS  # counted, not kept
    values = [float(k % 97) for k in range(3 * tasks.TIMING_WINDOW)]
    for k in range(0, len(values), 7):  # as the controller adds them: a few per tick
        task.astar_ms.extend(values[k : k + 7])
    assert len(task.astar_ms.recent) == tasks.TIMING_WINDOW
    summary = task.public()["astar_ms"]
    assert summary["count"] == len(values) and summary["max"] == 96.0
    assert summary["median"] == pytest.approx(float(np.median(values[-tasks.TIMING_WINDOW :])))


def test_the_service_keeps_the_last_tasks_only() -> None:
    with make_client() as client:
        ids = []
        for k in range(tasks.KEEP_TASKS + 4):
            body = {"goal": [0.45, 0.25, 0.25] if k % 2 == 0 else [0.42, 0.1, 0.26], "q_start": PAPER_START_Q}
            r = client.post("/tasks", json=body)
            assert r.status_code == 201, r.text
            ids.append(r.json()["id"])
            assert client.delete(f"/tasks/{ids[-1]}").status_code == 200
        kept = [t["id"] for t in client.get("/tasks").json()]
        assert kept == ids[-tasks.KEEP_TASKS :]
        assert client.get(f"/tasks/{ids[0]}").status_code == 404


def test_request_obstacles_are_cached_in_a_bounded_cache() -> None:
    planning.cached_obstacles.cache_clear()
    with make_client() as client:
        for k in range(planning.OBSTACLE_CACHE_SIZE + 20):
            body = {"q": PAPER_START_Q, "position": [0.45, 0.25, 0.25], "obstacles": [box(k)]}
            assert client.post("/reconfigure", json=body).status_code in (200, 409)
        info = planning.cached_obstacles.cache_info()
        assert info.currsize == info.maxsize == planning.OBSTACLE_CACHE_SIZE
        # The same list again is a hit, and planning with it gives the same answer.
        body = {"q": PAPER_START_Q, "position": [0.45, 0.25, 0.25], "obstacles": [box(1000)]}
        first = client.post("/reconfigure", json=body).json()
        hits = planning.cached_obstacles.cache_info().hits
        again = client.post("/reconfigure", json=body).json()
        assert planning.cached_obstacles.cache_info().hits == hits + 1
        assert again["q"] == first["q"]


def test_the_world_holds_at_most_its_obstacle_limit() -> None:
    with make_client() as client:
        r = client.put("/obstacles", json={"obstacles": [box(k) for k in range(MAX_WORLD_OBSTACLES + 1)]})
        assert r.status_code == 422
        assert client.get("/obstacles").json()["obstacles"] == []


def test_connections_of_clients_that_left_are_released() -> None:
    with ServerThread(make_app(), timeout=60) as srv:
        connections = srv.server.server_state.connections
        base = len(connections)
        for _ in range(20):
            with websockets.sync.client.connect(f"{srv.ws_url}/ws/state") as ws:
                ws.recv(timeout=5)
            with websockets.sync.client.connect(f"{srv.ws_url}/ws/obstacles") as ws:
                ws.send('{"stamp": 1.0, "obstacles": []}')
                ws.recv(timeout=5)
        with httpx.Client(base_url=srv.url) as http:
            for _ in range(20):
                assert http.get("/health").status_code == 200
        deadline = time.monotonic() + 5.0
        while len(connections) > base and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(connections) <= base, f"{len(connections) - base} connections of gone clients remain"
