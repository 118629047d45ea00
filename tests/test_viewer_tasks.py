"""The viewer's GUI drives the same functions as /tasks and /replay: start / stop buttons, the goal
gizmo, the safety-distance slider and the scenario picker (a real viser server on a free port)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_fixtures import small_database

from benchmarks.harness import free_port, port_is_free
from planner import load_scenario
from server.main import create_app
from server.settings import Settings


@pytest.fixture(scope="module")
def rt():
    db = small_database()
    port = free_port()
    app = create_app(Settings(viewer_port=port), robot=db.robot, database=db)
    with TestClient(app):
        yield app.state.runtime
    assert port_is_free(port)


def test_start_and_stop_buttons_run_a_task_to_the_gizmo_with_the_sliders_safety_distance(rt):
    v = rt.viewer
    assert "paper-sim-1" in v.scenarios
    v.node("slider").value = 0.035  # as if dragged: OperatorInputs follow
    assert rt.operator.safety_distance_m == 0.035
    goal = np.array([0.45, 0.4, 0.3])
    v.set_goal(goal)
    np.testing.assert_allclose(v.node("gizmo").position, goal)
    v.request_start_task()
    task = rt.tasks.active
    assert task is not None and task.options.safety_distance == 0.035
    np.testing.assert_allclose(task.goal, goal)
    time.sleep(0.2)
    v.request_stop_task()
    assert task.state == "stopped" and rt.tasks.active is None
    assert rt.state.snapshot().task_state == "stopped"


def test_a_refused_start_is_shown_as_an_event(rt):
    rt.viewer.set_goal([1.5, 0.0, 0.3])  # outside the A* grid (the workspace)
    rt.viewer.request_start_task()
    assert rt.tasks.active is None
    last = rt.state.snapshot().events[-1]
    assert last.kind == "task_error" and "outside the planning workspace" in last.message


def test_the_scenario_picker_replays_its_obstacles_and_moves_the_goal(rt):
    v = rt.viewer
    v.node("scenario").value = "paper-sim-2"
    v.request_replay()
    try:
        deadline = time.monotonic() + 5
        while rt.world.snapshot().ids != ("box",) and time.monotonic() < deadline:
            time.sleep(0.02)
        w = rt.world.snapshot()
        assert w.ids == ("box",) and w.feed_age() is not None and w.feed_age() < 0.1
        scenario = load_scenario("paper-sim-2")
        np.testing.assert_allclose(w.obstacles[0].position, scenario.obstacles[0].keyframes[0].position)
        np.testing.assert_allclose(rt.operator.goal, scenario.goal)  # the gizmo went to its goal
        assert rt.replay.status()["scenario"] == "paper-sim-2" and rt.replay.running
    finally:
        v.request_stop_replay()
    assert not rt.replay.running
