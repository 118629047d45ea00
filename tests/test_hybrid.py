"""The hybrid planner's control-tick loop: it reaches goals, never commands an unsafe motion,
re-plans when the path is blocked, and holds (saying why) when nothing is safe."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import kinematics as K
from planner.collision import FclChecker
from planner.errors import InvalidInput
from planner.hybrid import HybridOptions, HybridPlanner
from planner.obstacles import make_obstacle

START_Q = np.array([3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0])  # tool at (0.42, 0.10, 0.26)
GOAL = np.array([0.42, 0.40, 0.26])


@pytest.fixture(scope="module")
def planner(default_db):
    return HybridPlanner(default_db.robot, default_db)


def test_free_world_reaches_goal_tracking_the_path(planner):
    result = planner.plan(START_Q, GOAL, lambda t: [], max_duration_s=10)
    assert result.reached_goal and result.final_state == "goal_reached"
    assert result.count("reconfigure") == 0 and result.count("hold") == 0
    assert np.max(result.tracking_error) < 1e-3  # eq. 5 steps, iterated, keep the tool on the path
    assert np.linalg.norm(result.tool[-1] - GOAL) < 1e-3
    # Bounded joint and tool speed.
    dt = np.diff(result.times)
    assert np.all(np.abs(np.diff(result.q, axis=0)) <= planner.options.max_joint_speed * dt[:, None] + 1e-9)
    v = np.linalg.norm(np.diff(result.tool, axis=0), axis=1) / dt
    assert v.max() <= planner.options.max_tool_speed * 1.05  # first-order bound on the tool speed


def test_goal_enclosed_by_an_obstacle_holds_and_says_why(planner):
    cage = make_obstacle("cage", "sphere", GOAL, radius=0.08)
    session = planner.session(START_Q, GOAL)
    r = session.step([cage], 0.02)
    assert r.state == "holding"
    np.testing.assert_array_equal(r.q, START_Q)
    assert any(e.kind == "hold" and "A*" in e.detail for e in r.events)


def test_a_new_obstacle_on_the_path_triggers_a_replan(planner):
    session = planner.session(START_Q, GOAL)
    for _ in range(5):
        session.step([], 0.02)
    wall = make_obstacle("wall", "box", [0.42, 0.25, 0.26], size=[0.1, 0.02, 0.1])
    r = session.step([wall], 0.02)
    assert any(e.kind == "replan" and "blocks" in e.detail for e in r.events)
    assert session.waypoints is not None
    # The new path keeps the tool point away from the wall by the A* inflation.
    d = wall.distance(session.waypoints)
    assert d.min() >= planner.inflation() - 1e-9


@settings(max_examples=8, deadline=None)
@given(
    y=st.floats(0.0, 0.45),
    z=st.floats(0.35, 0.7),
    speed=st.floats(0.2, 1.5),
)
def test_never_commands_a_motion_into_a_person(planner, y, z, speed):
    """A person's arm sweeps in at random height and speed; every commanded tick motion is
    checked here, independently, with FCL at the tick's own obstacles."""
    checker = FclChecker(planner.robot)
    session = planner.session(START_Q, GOAL)
    q_prev = START_Q.copy()
    t = 0.0
    for _ in range(150):
        t += 0.02
        x = max(0.55, 1.2 - speed * t)
        arm = make_obstacle(
            "arm", "capsule", [x, y, z], orientation=[0.70710678, 0, 0.70710678, 0], radius=0.05, length=0.4
        )
        r = session.step([arm], 0.02, t=t)
        if not np.array_equal(r.q, q_prev):
            for s in np.linspace(0, 1, 6):
                q = q_prev + s * (r.q - q_prev)
                assert checker.distance(q, [arm]) > 0.0
        q_prev = r.q.copy()
        if r.state == "goal_reached":
            break


def test_holding_when_a_person_walks_into_the_arm(planner):
    """A person standing on the arm: no motion is safe, so the arm holds and stays put."""
    session = planner.session(START_Q, GOAL)
    frames = K.link_frames(planner.robot, START_Q)[0]
    elbow = frames[3, :3, 3]
    person = make_obstacle("person", "sphere", elbow, radius=0.12)
    r = session.step([person], 0.02)
    assert r.state == "holding"
    np.testing.assert_array_equal(r.q, START_Q)
    assert r.events and r.events[-1].kind == "hold"


def test_bad_inputs_are_rejected(planner):
    with pytest.raises(InvalidInput, match="goal"):
        planner.session(START_Q, [0.4, np.nan, 0.3])
    with pytest.raises(InvalidInput, match="q_start"):
        planner.session(START_Q[:5], GOAL)
    with pytest.raises(InvalidInput, match="dt"):
        planner.session(START_Q, GOAL).step([], 0.0)
    with pytest.raises(InvalidInput, match="safety_distance"):
        HybridOptions(safety_distance=-0.01)


def test_database_for_another_robot_is_refused(default_db):
    from planner.robot import load_robot

    with pytest.raises(InvalidInput, match="ur10e"):
        HybridPlanner(load_robot("ur10e"), default_db)


def test_an_online_session_keeps_no_history_but_hands_out_every_event_and_timing(planner):
    """keep_history=False (the service's tasks, which may hold for hours): the session's own
    lists stay bounded while every event still reaches the StepResults and every planning time
    comes out of take_timings exactly once; the batch default keeps them all."""
    wall = make_obstacle("wall", "box", [0.42, 0.25, 0.26], size=[0.1, 0.02, 0.1])
    cage = make_obstacle("cage", "sphere", GOAL, radius=0.08)
    runs = {}
    for keep in (True, False):
        session = planner.session(START_Q, GOAL, keep_history=keep)
        events, astar_ms, omrm_ms = [], [], []
        for k in range(60):
            world = [] if k < 5 else ([wall] if k < 30 else [wall, cage])  # replans, then holds
            events += session.step(world, 0.02).events
            a, o = session.take_timings()
            astar_ms += a
            omrm_ms += o
            if not keep:
                assert session.events == [] and session.astar_ms == [] and session.omrm_ms == []
                assert len(session.tracking_error) <= session.HISTORY
        assert session.take_timings() == ([], [])  # handed out once
        runs[keep] = ([(e.kind, e.step) for e in events], len(astar_ms), len(omrm_ms))
        if keep:
            assert [(e.kind, e.step) for e in session.events] == runs[keep][0]
            assert len(session.astar_ms) == len(astar_ms) > 0
    assert runs[True] == runs[False]  # the same run either way
    assert any(kind == "hold" for kind, _ in runs[False][0])


def test_a_reconfiguration_follows_omrms_transition_through_via(default_db, monkeypatch):
    """When OMRM answers with a ``via`` (its straight motion to the answer collides, the one
    through via does not), the executor passes through via instead of cutting the corner.
    Here every answer gets a via off the straight line: a wrist-3 turn, which moves no
    capsule and not the tool point, so the run stays as safe as OMRM's own answers."""
    from dataclasses import replace

    from planner import omrm
    from planner.scenarios import load_scenario
    from planner.scenarios.runner import run_scenario

    real = omrm.reconfigure
    vias: list[np.ndarray] = []

    def with_via(db, q, target, obstacles, options, checker=None):
        res = real(db, q, target, obstacles, options, checker=checker)
        if not res.ok or res.via is not None:
            return res
        via = q + 0.5 * (res.q - q) + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
        vias.append(via)
        return replace(res, via=via)

    monkeypatch.setattr(omrm, "reconfigure", with_via)
    summary, result = run_scenario(load_scenario("hover-near-path"), default_db, mode="paper")
    assert summary["reached_goal"] and summary["collisions"] == 0
    used = [e for e in result.events if e.kind == "reconfigure"]
    assert used and len(vias) >= len(used)
    decisions = sorted(
        {e.t for e in result.events if e.kind in ("reconfigure", "replan", "fallback", "hold")}
    )
    reached = 0
    for e in used:
        assert e.data["via"] is not None
        q0, via = np.array(e.data["q_old"]), np.array(e.data["via"])
        i = int(np.argmin(np.abs(result.times - e.t)))
        end = next((t for t in decisions if t > e.t + 1e-9), np.inf)
        # Until the arm is at via (or a later decision replaces the motion), every executed
        # configuration lies on the straight leg q_old -> via, not on q_old -> q_new.
        while i < len(result.times) and result.times[i] < end - 1e-9:
            q, d = result.q[i], via - q0
            s = float(np.clip(np.dot(q - q0, d) / np.dot(d, d), 0.0, 1.0))
            assert np.max(np.abs(q - (q0 + s * d))) < 1e-9, (e.t, result.times[i])
            if np.max(np.abs(q - via)) < 1e-9:
                reached += 1
                break
            i += 1
    assert reached >= len(used) // 2, (reached, len(used))
