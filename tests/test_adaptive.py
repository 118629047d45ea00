"""The adaptive mode's hysteresis and speed scaling (planner/safety/adaptive.py, planner/hybrid/session.py).

Issue 8, items 3 and 4: once reconfigured the arm stays in its configuration family while that
is safe, a person whose required separation flickers (a hovering hand's tremor) or who moves
away does not set off reconfigurations, and between S_p and S_p + margin the arm slows down
instead, recovering its speed as soon as the margin allows.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from planner import collision
from planner.hybrid import HybridOptions, HybridPlanner, Session
from planner.obstacles import make_obstacle
from planner.safety.adaptive import AdaptiveOptions
from planner.scenarios import load_scenario
from planner.scenarios.runner import run_scenario
from planner.scenarios.schema import Jitter, Scenario

START_Q = np.array([2.7586, -1.7826, 1.8556, -1.7435, -1.83, 0.0])  # tool at (0.42, -0.10, 0.30)
GOAL = np.array([0.42, 0.40, 0.30])
DT = 0.02


@pytest.fixture(scope="module")
def planner(default_db):
    return HybridPlanner(default_db.robot, default_db, options=HybridOptions(mode="adaptive"))


@pytest.fixture(scope="module")
def runs(default_db):
    """Both modes of the hovering and the passing scenario, run once for the module."""
    out = {}
    for name in ("hover-near-path", "walk-past"):
        scenario = load_scenario(name)
        out[name] = {m: run_scenario(scenario, default_db, mode=m) for m in ("paper", "adaptive")}
    return out


def _beside_the_gripper(
    planner: HybridPlanner, gap: float, radius: float, direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
) -> np.ndarray:
    """A sphere centre ``gap`` [m] (surface to surface) beside the gripper (the last capsule)
    of START_Q, in ``direction`` (unit; default +x) from the top of its axis."""
    segs = collision.segments(planner.robot, START_Q)[0]
    k = len(segs) - 1
    top = segs[k, 0]
    return top + np.asarray(direction) * (planner.robot.capsule_radius[k] + radius + gap)


def _run(session: Session, world_at, ticks: int) -> list:
    events = []
    for i in range(ticks):
        r = session.step(world_at(i), DT, t=(i + 1) * DT)
        events += list(r.events)
        if r.state == "goal_reached":
            break
    return events


def test_hovering_hand_reconfigures_less_than_paper_mode(runs):
    """Target: adaptive reconfigurations <= 0.7 x paper mode's on the hovering scenario, and
    the scenario does exercise the paper's limitation (paper mode re-plans repeatedly)."""
    paper, adaptive = (runs["hover-near-path"][m][0] for m in ("paper", "adaptive"))
    assert paper["reconfigurations"] >= 5, paper["reconfigurations"]
    assert adaptive["reconfigurations"] <= 0.7 * paper["reconfigurations"], (paper, adaptive)
    assert adaptive["separation_violations"] == 0 and adaptive["collisions"] == 0
    # The band absorbed triggers a single threshold would have turned into reconfigurations.
    assert adaptive["reconfigurations_avoided"] >= 1


def test_a_person_walking_away_triggers_no_reconfiguration(runs):
    """walk-past: paper mode reconfigures while the person slides past; adaptive mode, which
    sees the person moving away (after t = 0.25 s), never does."""
    paper, _ = runs["walk-past"]["paper"]
    adaptive, result = runs["walk-past"]["adaptive"]
    assert paper["reconfigurations"] >= 2
    assert result.count("reconfigure") == 0, [e.detail for e in result.events if e.kind == "reconfigure"]
    assert adaptive["collisions"] == 0 and adaptive["separation_violations"] == 0
    assert adaptive["reached_goal"]


@pytest.mark.parametrize("name", ["hover-near-path", "walk-past"])
def test_adaptive_mode_is_at_most_20_percent_slower_than_paper_mode(runs, name):
    """Issue 8's time target: adaptive time to goal <= 1.2 x paper mode's (hover-near-path
    took 3.72 s against 2.70 s before reconfigurations could reach a waypoint ahead)."""
    paper, adaptive = (runs[name][m][0] for m in ("paper", "adaptive"))
    assert paper["reached_goal"] and adaptive["reached_goal"]
    assert adaptive["time_to_goal_s"] <= 1.2 * paper["time_to_goal_s"], (paper, adaptive)


@pytest.mark.parametrize("name", ["hover-near-path", "walk-past"])
def test_scenario_metrics_report_the_hysteresis(runs, name):
    summary, result = runs[name]["adaptive"]
    for key in ("reconfigurations_avoided", "returns", "returns_deferred", "slowed_ticks"):
        assert isinstance(summary[key], int) and summary[key] >= 0
    assert summary["returns"] == result.count("return")


def test_moving_away_is_ignored_and_moving_closer_is_not(planner):
    """A person 6 cm beside the gripper (beyond S_static + creep room + d_s = 5.1 cm when not
    approaching): walking away at 1 m/s sets nothing off; the same
    person walking in makes the arm stop or slow (so the first half can fail)."""
    centre = _beside_the_gripper(planner, 0.06, 0.08)

    def person(v: float):
        def world(i: int):
            p = centre + np.array([v * i * DT, 0.0, 0.0])
            return [make_obstacle("p", "sphere", p, radius=0.08, velocity=[v, 0.0, 0.0], role="person")]

        return world

    away = _run(planner.session(START_Q, GOAL), person(1.0), 30)
    assert not [e for e in away if e.kind in ("reconfigure", "fallback", "hold")], [e.kind for e in away]
    towards = _run(planner.session(START_Q, GOAL), person(-1.0), 3)
    assert any(e.kind in ("hold", "reconfigure", "fallback", "slow") for e in towards)


DRIFTING_HAND = {
    # hover-near-path as it shipped before 2026-12: the hand drifts 3.6 cm back and forth once
    # a second, so its approach speed (and S_h with it) jumps at every reversal. Adaptive mode
    # reconfigured there once per control tick (32 times) while the grown requirement stood
    # inside the arm's current configuration.
    "name": "drifting-hand",
    "start_q": START_Q.tolist(),
    "goal": GOAL.tolist(),
    "max_duration_s": 20,
    "obstacles": [
        {
            "id": "hand",
            "kind": "sphere",
            "role": "person",
            "radius": 0.06,
            "keyframes": [
                {"t": float(t), "position": [0.50, 0.16, 0.56] if t % 2 == 0 else [0.50, 0.19, 0.54]}
                for t in range(6)
            ],
        }
    ],
}


def test_a_jumping_requirement_does_not_reconfigure_every_tick(default_db):
    """When the person's approach speed jumps so that the required separation reaches the
    configuration the arm already has, the arm goes on (slowed, coming no closer) instead of
    reconfiguring at every new frame."""
    summary, result = run_scenario(Scenario.model_validate(DRIFTING_HAND), default_db, mode="adaptive")
    assert summary["reached_goal"] and summary["separation_violations"] == 0
    times = [round(e.t, 2) for e in result.events if e.kind == "reconfigure"]
    assert len(times) <= 5, times
    assert summary["reconfigurations_avoided"] >= 1


def test_speed_scales_down_near_a_person_and_recovers_at_once(planner):
    """Between S_p and S_p + margin the tick's motion is scaled (not held); the tick after the
    person leaves, the arm is back at full speed. The hand is ahead of the gripper (the path
    runs in +y): the same hand beside it (+x), which the arm passes, does not slow it."""
    ahead = _beside_the_gripper(planner, 0.12, 0.06, (0.0, 1.0, 0.0))
    hand = [make_obstacle("hand", "sphere", ahead, radius=0.06, role="person")]
    session = planner.session(START_Q, GOAL)
    scales = [session.step(hand, DT, t=(i + 1) * DT).speed_scale for i in range(5)]
    assert 0.0 < min(scales) < 1.0 and session.state == "running"
    assert session.step([], DT, t=6 * DT).speed_scale == 1.0
    beside = [replace(hand[0], position=_beside_the_gripper(planner, 0.12, 0.06))]
    session = planner.session(START_Q, GOAL)
    assert min(session.step(beside, DT, t=(i + 1) * DT).speed_scale for i in range(5)) == 1.0


def test_speed_scale_keeps_the_directed_protective_distance(planner):
    """The tick's motion scaled by adaptive.speed_scale keeps, after the tick, the clearance to
    a person (ahead of the gripper's tip, or behind it) at least S_p with the robot's directed
    speed towards them (separation_margins at the scaled motion)."""
    from planner.safety import adaptive
    from planner.safety.separation import separation_margins

    robot, params = planner.robot, adaptive.separation_params(planner.robot, adaptive.AdaptiveOptions(), 0.02)
    rng = np.random.default_rng(7)
    segs = collision.segments(robot, START_Q)[0]
    tip = segs[-1, 1]
    moved = 0
    for _ in range(20):
        dq = rng.uniform(-1.0, 1.0, 6)
        h = 1e-6
        v = (collision.segments(robot, START_Q + h * dq)[0][-1, 1] - tip) / h  # the tip's velocity
        ahead, behind = (
            make_obstacle(
                "p", "sphere", tip + sign * (0.25 * v / np.linalg.norm(v)), radius=0.05, role="person"
            )
            for sign in (1.0, -1.0)
        )
        scales = []
        for person in (ahead, behind):
            view = adaptive.assess(
                robot, START_Q, [person], params, adaptive.AdaptiveOptions(), safety_distance=0.02, dt=DT
            )
            s = adaptive.speed_scale(robot, view, START_Q, dq, params, DT)
            assert 0.0 <= s <= 1.0
            scales.append(s)
            if s == 0.0:
                continue  # a hold: the arm keeps no speed-dependent distance
            q1 = START_Q + s * dq * DT
            after = collision.min_clearance(
                robot, collision.segments(robot, q1), collision.ObstacleSet.from_obstacles([person])
            )[0]
            s_p = separation_margins(robot, START_Q, s * dq, [person], params)[0]
            assert after >= s_p - 1e-4, (after, s_p, s)
        moved += sum(x > 0.0 for x in scales)
    assert moved >= 20  # most cases moved (the others held: a person inside S_static)


def test_jitter_is_seeded_bounded_and_its_velocity_is_the_slope():
    j = Jitter(amplitude_m=0.002, period_s=0.05, seed=3)
    ts = np.linspace(0.0, 3.0, 301)
    offsets = np.array([j.offset(t)[0] for t in ts])
    assert np.all(np.abs(offsets) <= 0.002 + 1e-12)
    np.testing.assert_array_equal(
        offsets, np.array([Jitter(amplitude_m=0.002, period_s=0.05, seed=3).offset(t)[0] for t in ts])
    )
    assert not np.array_equal(
        offsets, np.array([Jitter(amplitude_m=0.002, period_s=0.05, seed=4).offset(t)[0] for t in ts])
    )
    t, h = 1.012, 1e-6  # inside one 50 ms segment: the velocity is the finite difference
    (a, v), (b, _) = j.offset(t), j.offset(t + h)
    np.testing.assert_allclose((b - a) / h, v, rtol=1e-6, atol=1e-9)
    # Far times do not change earlier offsets (one seeded sequence, read in blocks).
    assert np.array_equal(j.offset(0.3)[0], Jitter(amplitude_m=0.002, period_s=0.05, seed=3).offset(0.3)[0])
    j.offset(500.0)
    assert np.array_equal(j.offset(0.3)[0], offsets[30])


def test_a_reconfiguration_ahead_keeps_the_tool_in_the_corridor_and_saves_time(runs, default_db):
    """hover-near-path: a reconfiguration reaches a waypoint ahead while the tool advances; the
    executed tool point (every tick, not the planner's samples) stays within ee_clearance of
    the path it skipped, and the run is faster than reconfiguring at the current waypoint."""
    summary, result = runs["hover-near-path"]["adaptive"]
    ahead_events = [e for e in result.events if e.kind == "reconfigure" and e.data["waypoints_ahead"] > 0]
    assert ahead_events, [e.detail for e in result.events if e.kind == "reconfigure"]
    tol = HybridOptions().ee_clearance
    for e in ahead_events:
        corridor = np.array(e.data["corridor"])
        i = int(np.searchsorted(result.times, e.t - 1e-9))
        q_new = np.array(e.data["q_new"])
        ticks = 0
        while not np.allclose(result.q[i], q_new, atol=1e-9):
            i += 1
            ticks += 1
            assert _distance_to_polyline(result.tool[i], corridor) <= tol + 1e-3, (e.t, i)
        assert ticks > 1
    at_waypoint = replace(HybridOptions(), adaptive=AdaptiveOptions(ahead_queries=0))
    slow, slow_result = run_scenario(
        load_scenario("hover-near-path"), default_db, at_waypoint, mode="adaptive"
    )
    assert all(e.data["waypoints_ahead"] == 0 for e in slow_result.events if e.kind == "reconfigure")
    assert summary["time_to_goal_s"] < slow["time_to_goal_s"], (summary, slow)
    assert slow["separation_violations"] == 0


def _distance_to_polyline(p: np.ndarray, polyline: np.ndarray) -> float:
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0, 1)
    return float(np.min(np.linalg.norm(p - (a + u[:, None] * ab), axis=1)))


def test_motion_time_is_the_executors_time(default_db):
    """planner.hybrid.ahead.motion_time against the executor itself: a session stepping a straight
    joint motion at the same bounds takes the same time (to a tick); a wrist-3 turn, which does
    not move the tool point, takes exactly its joint time."""
    from planner.hybrid import ahead

    robot = default_db.robot
    turn = START_Q + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.7])
    assert ahead.motion_time(robot, START_Q, turn, 1.0, 0.25) == pytest.approx(0.7)
    rng = np.random.default_rng(3)
    planner = HybridPlanner(robot, default_db)
    for _ in range(4):
        q1 = START_Q + rng.uniform(-0.4, 0.4, 6)
        session = planner.session(START_Q, GOAL)
        session.waypoints, session.k, session.targets = np.zeros((1, 3)), 0, [q1]
        session.occupied = np.zeros(planner.grid.shape, dtype=bool)
        ticks = 0
        while session.targets:
            session.q = session._advance(DT)
            ticks += 1
            if np.allclose(session.q, q1, atol=1e-12):
                break
        predicted = ahead.motion_time(robot, START_Q, q1, 1.0, 0.25, samples=64)
        assert abs(ticks * DT - predicted) <= 2 * DT, (ticks * DT, predicted)


def test_index_within_and_corridor_deviation(default_db):
    from planner.hybrid import ahead

    wp = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.2, 0.0], [0.0, 0.3, 0.0]])
    start = np.array([0.0, -0.05, 0.0])
    assert ahead.index_within(start, wp, 0, 0.0) == 0  # k itself at least
    assert ahead.index_within(start, wp, 0, 0.16) == 1
    assert ahead.index_within(start, wp, 1, 0.25) == 2
    assert ahead.index_within(start, wp, 0, 10.0) == 3
    assert ahead.path_length(start, wp) == pytest.approx(0.35)
    # The tool of a straight joint motion, sampled densely, against its own end points' segment.
    robot = default_db.robot
    q1 = START_Q + np.array([0.3, -0.2, 0.25, 0.1, 0.4, 0.0])
    from planner import kinematics as K

    ends = K.tool_position(robot, np.vstack([START_Q, q1]))
    dense = K.tool_position(robot, START_Q + np.linspace(0, 1, 401)[:, None] * (q1 - START_Q))
    exact = max(_distance_to_polyline(p, ends) for p in dense)
    got = ahead.corridor_deviation(robot, START_Q, q1, ends)
    assert 0.0 < got <= exact + 1e-12 and got >= 0.9 * exact
    assert ahead.corridor_deviation(robot, START_Q, START_Q, ends[:1]) == pytest.approx(0.0, abs=1e-12)
