"""POST /path, /reconfigure and /plan through TestClient: answers cross-checked with the planner, and every error."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from server_fixtures import PAPER_START_Q, make_client

from planner import InvalidInput, tool_position
from server.settings import Settings

GOAL = [0.45, 0.25, 0.25]
BOX = {"id": "box", "kind": "box", "position": [0.45, 0.25, 0.4], "size": [0.3, 0.1, 0.1]}  # paper-sim-1


@pytest.fixture(scope="module")
def client():
    with make_client() as c:
        yield c


def walls_around(p: list[float], d: float = 0.15, t: float = 0.02) -> list[dict]:
    """Six thin boxes enclosing ``p``: a free goal with no way in."""
    out = []
    for i, axis in enumerate("xyz"):
        for sign in (-1, 1):
            pos = list(p)
            pos[i] += sign * d
            size = [2 * d + t] * 3
            size[i] = t
            out.append(
                {"id": f"wall-{axis}{'p' if sign > 0 else 'm'}", "kind": "box", "position": pos, "size": size}
            )
    return out


def error(r, status: int, name: str) -> str:
    assert r.status_code == status, r.text
    assert r.json()["error"] == name, r.text
    return str(r.json()["detail"])


# --- /path -----------------------------------------------------------------------------------


def test_path_goes_around_the_request_obstacles(client):
    start = [0.45, 0.05, 0.4]
    goal = [0.45, 0.45, 0.4]
    free = client.post("/path", json={"start": start, "goal": goal}).json()
    around = client.post("/path", json={"start": start, "goal": goal, "obstacles": [BOX]}).json()
    assert free["waypoints"][0] == start and free["waypoints"][-1] == goal
    assert free["world_version"] == 0 and around["world_version"] is None
    assert around["inflation_m"] == pytest.approx(0.07)  # ee_clearance 0.05 + safety 0.02
    assert np.isclose(free["length_m"], 0.4, atol=0.03)
    assert around["length_m"] > free["length_m"] + 0.05
    # Every waypoint keeps the inflation away from the box (a point-box distance, independently).
    P = np.array(around["waypoints"])
    c, h = np.array(BOX["position"]), np.array(BOX["size"]) / 2
    d = np.linalg.norm(np.maximum(np.abs(P - c) - h, 0.0), axis=1)
    assert d.min() >= 0.07 - 1e-9
    assert around["time_ms"] > 0 and around["expanded"] > 0 and around["cells"] >= 2


def test_path_uses_the_live_world_and_request_obstacles_do_not_change_it(client):
    start, goal = [0.45, 0.05, 0.4], [0.45, 0.45, 0.4]
    put = client.put("/obstacles", json={"obstacles": [BOX]}).json()
    try:
        live = client.post("/path", json={"start": start, "goal": goal}).json()
        assert live["world_version"] == put["version"] and live["length_m"] > 0.45
        client.post("/path", json={"start": start, "goal": goal, "obstacles": []})
        assert client.get("/obstacles").json()["version"] == put["version"]
    finally:
        client.put("/obstacles", json={"obstacles": []})


def test_path_errors(client):
    r = client.post("/path", json={"start": [0.42, 0.1, 0.5], "goal": [1.5, 0.0, 0.0]})
    assert "outside the planning workspace" in error(r, 422, "OutsideWorkspace")
    r = client.post("/path", json={"start": [0.42, 0.1, 0.5], "goal": [0.45, 0.25, 0.44], "obstacles": [BOX]})
    assert "inflated obstacle" in error(r, 422, "InObstacle")  # an occupied goal
    walls = walls_around(GOAL)
    body = {
        "start": [0.42, 0.1, 0.6],
        "goal": GOAL,
        "obstacles": walls,
        "safety_distance": 0.0,
        "ee_clearance": 0,
    }
    assert "cut off" in error(client.post("/path", json=body), 409, "NoPath")
    nan = '{"start": [NaN, 0.1, 0.3], "goal": [0.4, 0.2, 0.3]}'
    r = client.post("/path", content=nan, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "finite" in r.json()["detail"]
    r = client.post("/path", json={"start": [0.4, 0.1], "goal": GOAL})
    assert r.status_code == 422 and "start" in r.json()["detail"]
    r = client.post("/path", json={"start": [0.4, 0.1, 0.3], "goal": GOAL, "safety_distance": -0.1})
    assert r.status_code == 422
    r = client.post("/path", json={"start": [0.4, 0.1, 0.3], "goal": GOAL, "obstacles": [BOX, BOX]})
    assert r.status_code == 422 and "unique" in r.json()["detail"]


# --- /reconfigure ----------------------------------------------------------------------------


def test_reconfigure_returns_a_free_configuration_at_the_position(client, ur5e):
    body = {"position": GOAL, "q": PAPER_START_Q, "obstacles": [BOX]}
    r = client.post("/reconfigure", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    q = np.array(out["q"])
    assert np.linalg.norm(tool_position(ur5e, q)[0] - GOAL) == pytest.approx(out["position_error"], abs=1e-9)
    assert out["position_error"] < 0.01  # within zeta
    dq = q - np.array(PAPER_START_Q)
    assert out["joint_change"]["rmse_rad"] == pytest.approx(np.sqrt(np.mean(dq**2)), abs=1e-9)
    assert out["joint_change"]["mean_abs_rad"] == pytest.approx(np.mean(np.abs(dq)), abs=1e-9)
    assert 1 <= out["checked"] <= out["candidates"] and out["world_version"] is None
    assert out["timings_ms"]["total"] > 0
    assert out["via"] is None or len(out["via"]) == 6  # present, a configuration when given
    # Without the box the nearest candidate is (much) closer to the current configuration.
    free = client.post("/reconfigure", json={"position": GOAL, "q": PAPER_START_Q}).json()
    assert free["joint_change"]["rmse_rad"] < out["joint_change"]["rmse_rad"]


def test_when_the_search_bound_runs_out_the_fallback_answers_with_a_checked_path(ur5e):
    """POST /reconfigure never calls "none free" what a bound cut short: the fallback plans instead."""
    from planner.collision import ObstacleSet, check_motion
    from planner.obstacles import obstacle_from_dict

    body = {"position": GOAL, "q": PAPER_START_Q, "obstacles": [BOX]}
    with make_client(reconfigure_budget_ms=1e-6) as tight:  # the bound ends the search at once
        r = tight.post("/reconfigure", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    path = np.array(out["path"])
    assert path.shape[1] == 6 and len(path) >= 2 and out["rank"] is None and out["via"] is None
    np.testing.assert_allclose(path[0], PAPER_START_Q, atol=1e-9)
    np.testing.assert_allclose(path[-1], out["q"], atol=0)
    assert out["position_error"] < 0.01 and out["timings_ms"]["fallback"] > 0
    assert np.linalg.norm(tool_position(ur5e, path[-1])[0] - GOAL) == pytest.approx(out["position_error"])
    ob = ObstacleSet.from_obstacles([obstacle_from_dict(BOX)])
    for a, b in itertools.pairwise(path):  # every leg free with the safety distance
        assert check_motion(ur5e, a, b, ob, 0.02, 0.005).free


def test_reconfigure_errors(client):
    tight = {"id": "at-target", "kind": "sphere", "position": GOAL, "radius": 0.01}
    r = client.post("/reconfigure", json={"position": GOAL, "q": PAPER_START_Q, "obstacles": [tight]})
    assert "collide" in error(r, 409, "NoCollisionFreeCandidate")
    r = client.post("/reconfigure", json={"position": [2.0, 0.0, 0.3], "q": PAPER_START_Q})
    assert "out of reach" in error(r, 422, "UnreachableTarget")
    r = client.post("/reconfigure", json={"position": GOAL, "q": PAPER_START_Q[:5]})
    assert r.status_code == 422 and "q" in r.json()["detail"]
    r = client.post("/reconfigure", json={"position": GOAL, "q": [7.0, *PAPER_START_Q[1:]]})
    assert "outside" in error(r, 422, "InvalidInput")
    nan = '{"position": [0.45, 0.25, 0.25], "q": [NaN, 0, 0, 0, 0, 0]}'
    r = client.post("/reconfigure", content=nan, headers={"content-type": "application/json"})
    assert r.status_code == 422
    r = client.post("/reconfigure", json={"position": GOAL, "q": PAPER_START_Q, "safety_distance": 0.9})
    assert r.status_code == 422


# --- /plan -----------------------------------------------------------------------------------


def test_plan_reaches_the_goal_around_the_box_with_reconfigurations(client, ur5e):
    body = {"goal": GOAL, "q_start": PAPER_START_Q, "obstacles": [BOX]}
    r = client.post("/plan", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["reached_goal"] and out["final_state"] == "goal_reached" and not out["subsampled"]
    kinds = [e["kind"] for e in out["events"]]
    assert kinds[0] == "replan" and kinds[-1] == "goal_reached" and "reconfigure" in kinds
    q = np.array(out["q"])
    assert q.shape == (out["ticks"] + 1, 6) and len(out["times"]) == len(q) == len(out["tool"])
    np.testing.assert_allclose(q[0], PAPER_START_Q)
    np.testing.assert_allclose(tool_position(ur5e, q), out["tool"], atol=1e-9)
    assert np.linalg.norm(np.array(out["tool"][-1]) - GOAL) < 0.011
    # Bounded joint speed: 1 rad/s at dt = 0.02 s.
    assert np.abs(np.diff(q, axis=0)).max() <= 1.0 * 0.02 + 1e-9
    assert out["astar_ms"]["count"] >= 1 and out["omrm_ms"]["count"] >= 1


def test_plan_subsamples_long_trajectories_and_defaults_to_the_arm(client):
    r = client.post("/plan", json={"goal": [0.49, 0.3, 0.32], "max_samples": 10})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["subsampled"] and len(out["q"]) <= 10 and out["ticks"] > 10
    assert out["times"][0] == 0.0 and out["times"][-1] == pytest.approx(out["duration_s"])
    np.testing.assert_allclose(out["q"][0], client.app.state.runtime.state.snapshot().q)


def test_plan_errors(client):
    r = client.post("/plan", json={"goal": [0.45, 0.25, 0.4], "q_start": PAPER_START_Q, "obstacles": [BOX]})
    assert "inflated obstacle" in error(r, 422, "InObstacle")  # the goal is occupied
    walls = walls_around(GOAL)
    r = client.post(
        "/plan", json={"goal": GOAL, "q_start": PAPER_START_Q, "obstacles": walls, "safety_distance": 0}
    )
    assert r.status_code in (409, 422), r.text  # no path in (or the start itself too close to a wall)
    r = client.post("/plan", json={"goal": [0.0, 0.0, 0.95], "q_start": PAPER_START_Q})
    assert "out of the robot's reach" in error(r, 422, "UnreachableTarget")
    r = client.post("/plan", json={"goal": [1.5, 0.0, 0.3], "q_start": PAPER_START_Q})
    assert "outside the planning workspace" in error(r, 422, "OutsideWorkspace")
    near_arm = {"id": "person", "kind": "capsule", "position": [0.42, 0.1, 0.3], "radius": 0.1, "length": 0.3}
    r = client.post("/plan", json={"goal": GOAL, "q_start": PAPER_START_Q, "obstacles": [near_arm]})
    assert "collides" in error(r, 409, "StartInCollision")
    r = client.post("/plan", json={"goal": GOAL, "q_start": PAPER_START_Q, "dt": 0.5})
    assert r.status_code == 422
    r = client.post("/plan", json={"goal": GOAL, "q_start": [0.0] * 7})
    assert r.status_code == 422


# --- the A* grid: the robot's whole workspace --------------------------------------------------

# The usual UR home pose (tool towards -x, at (-0.49, -0.13, 0.32) m): outside the paper's 1 m cube.
UR_HOME_Q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
WORKSPACE = {"lower": [-1.14, -1.14, 0.0], "upper": [1.16, 1.16, 1.32]}


def test_plan_from_the_ur_home_pose_reaches_a_goal_across_the_base(client):
    """Issue 16: this request was 422 OutsideGrid ("start_m [-0.492, -0.1335, 0.3178] m is outside the grid")."""
    home = tool_position(client.app.state.runtime.robot, np.array(UR_HOME_Q))[0]
    assert not in_the_paper_cube(home)
    r = client.post("/plan", json={"q_start": UR_HOME_Q, "goal": [0.5, 0.5, 0.4]})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["reached_goal"] and out["final_state"] == "goal_reached"
    assert np.linalg.norm(np.array(out["tool"][-1]) - [0.5, 0.5, 0.4]) < 1e-3
    np.testing.assert_allclose(out["tool"][0], home, atol=1e-9)  # from where the old grid did not reach


def in_the_paper_cube(p: np.ndarray) -> bool:
    """Whether the paper's old 1 m cube held ``p`` (x in [-0.1, 0.9), y in [-0.4, 0.6), z in [0, 1))."""
    return bool(np.all(p >= [-0.1, -0.4, 0.0]) and np.all(p < [0.9, 0.6, 1.0]))


def test_outside_the_workspace_and_in_an_obstacle_have_their_own_bodies(client):
    r = client.post("/path", json={"start": [0.42, 0.1, 0.5], "goal": [1.5, 0.0, 0.3]})
    assert r.status_code == 422
    body = r.json()
    assert body["error"] == "OutsideWorkspace" and body["point"] == [1.5, 0.0, 0.3]
    assert body["workspace"] == WORKSPACE and "nearest_free" not in body
    assert "x in [-1.140, 1.160)" in body["detail"]
    r = client.post("/path", json={"start": [0.45, 0.25, 0.43], "goal": [0.42, 0.1, 0.6], "obstacles": [BOX]})
    body = r.json()
    assert r.status_code == 422 and body["error"] == "InObstacle", body
    assert body["point"] == [0.45, 0.25, 0.43] and "workspace" not in body
    near = np.array(body["nearest_free"])
    # the nearest free cell centre keeps the inflation (0.07 m) from the box, and is close: the box's top
    # face is 0.05 m above the centre, so a free cell is within 0.05 + 0.07 + one cell diagonal
    c, h = np.array(BOX["position"]), np.array(BOX["size"]) / 2
    assert np.linalg.norm(np.maximum(np.abs(near - c) - h, 0.0)) > 0.07
    assert np.linalg.norm(near - [0.45, 0.25, 0.43]) < 0.05 + 0.07 + 0.035
    free = client.post("/path", json={"start": near.tolist(), "goal": [0.42, 0.1, 0.6], "obstacles": [BOX]})
    assert free.status_code == 200, free.text  # the nearest free cell is a start A* accepts
    r = client.post("/plan", json={"q_start": PAPER_START_Q, "goal": [0.45, 0.25, 0.42], "obstacles": [BOX]})
    assert r.json()["error"] == "InObstacle" and r.json()["cell"] and r.json()["nearest_free"]


def test_robot_reports_the_grid(client):
    robot = client.get("/robot").json()
    assert robot["grid"] == {**WORKSPACE, "cell": 0.02, "shape": [115, 115, 66]}
    assert robot["reach_m"] == 0.97


def test_settings_narrow_the_grid_inside_the_workspace():
    with make_client(grid_origin=(-0.1, -0.4, 0.0), grid_shape=(50, 50, 50)) as narrow:
        grid = narrow.get("/robot").json()["grid"]
        assert grid == {
            "lower": [-0.1, -0.4, 0.0],
            "upper": [0.9, 0.6, 1.0],
            "cell": 0.02,
            "shape": [50, 50, 50],
        }
        r = narrow.post("/plan", json={"q_start": UR_HOME_Q, "goal": [0.5, 0.5, 0.4]})
        assert r.json()["error"] == "OutsideWorkspace" and r.json()["workspace"] == {
            "lower": [-0.1, -0.4, 0.0],
            "upper": [0.9, 0.6, 1.0],
        }
    with make_client(grid_cell_m=0.05) as coarse:
        assert coarse.get("/robot").json()["grid"]["shape"] == [46, 46, 27]
    with (
        pytest.raises(InvalidInput, match="beyond ur5e's workspace grid"),
        make_client(grid_origin=(0.5, 0.0, 0.0), grid_shape=(50, 10, 10)),
    ):
        pass
    with pytest.raises(ValueError, match="both grid_origin"):
        Settings(grid_origin=(0.0, 0.0, 0.0))
