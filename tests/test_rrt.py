"""The compiled RRT-Connect: verified collision-free paths, determinism, clean failures."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner import collision as C
from planner import kinematics as K
from planner.errors import InvalidInput
from planner.obstacles import make_obstacle
from planner.rrt import RRTOptions, rrt_connect

SAFETY = 0.02


@pytest.fixture(scope="module")
def swing(ur5e):
    """Stretched arm swinging half a turn about the base, a sphere on the swept circle."""
    q0 = np.array([0.0, -0.3, 0.0, -np.pi / 2, 0.0, 0.0])
    q1 = q0.copy()
    q1[0] = np.pi
    p = K.capsule_segments(ur5e, q0)[0, 5, 1]
    sphere = make_obstacle("s", "sphere", [-p[1], p[0], p[2]], radius=0.08)
    return q0, q1, C.ObstacleSet.from_obstacles([sphere])


@pytest.fixture(scope="module")
def person_box_problem(ur5e):
    """A person and a box, and a start/goal pair whose straight motion collides."""
    ob = C.ObstacleSet.from_obstacles(
        [
            make_obstacle("person", "capsule", (0.35, -0.55, 0.75), radius=0.15, length=1.2),
            make_obstacle("box", "box", (0.5, 0.1, 0.15), size=(0.25, 0.25, 0.3)),
        ]
    )
    rng = np.random.default_rng(5)
    checker = C.FclChecker(ur5e)
    while True:  # seeded: free ends 1.5-2.5 rad apart whose straight motion collides
        q0 = rng.uniform(-np.pi, np.pi, 6)
        d = rng.normal(size=6)
        q1 = q0 + rng.uniform(1.5, 2.5) * d / np.linalg.norm(d)
        if (
            checker.is_free(q0, ob, SAFETY)
            and checker.is_free(q1, ob, SAFETY)
            and not C.motion_free(ur5e, q0, q1, ob, SAFETY, checker=checker)[0]
        ):
            return q0, q1, ob


def _independent_pass(robot, path, ob, safety):
    """FCL (a fresh checker) on samples at most 2 mm of capsule travel apart, both ends included."""
    checker = C.FclChecker(robot)
    for a, b in itertools.pairwise(path):
        for t in C.motion_samples(robot, a, b, 0.002):
            q = a + t * (b - a)
            assert checker.is_free(q, ob, safety), (a, b, t)


@pytest.mark.parametrize("problem", ["swing", "person_box_problem"])
def test_finds_a_verified_path_where_the_straight_motion_collides(ur5e, problem, request):
    q0, q1, ob = request.getfixturevalue(problem)
    checker = C.FclChecker(ur5e)
    assert checker.is_free(q0, ob, SAFETY) and checker.is_free(q1, ob, SAFETY)
    assert not C.motion_free(ur5e, q0, q1, ob, SAFETY, checker=checker)[0]
    res = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, time_limit_s=2.0, seed=1)
    assert res.ok, res.reason
    assert res.path.shape[1] == 6 and len(res.path) >= 3 and not res.path.flags.writeable
    np.testing.assert_array_equal(res.path[0], q0)
    np.testing.assert_array_equal(res.path[-1], q1)
    np.testing.assert_array_equal(res.goal, q1)
    assert res.edges > 0 and res.samples > 0 and res.attempts >= 1
    # every point of an edge keeps the safety distance (the pad), not only the samples
    _independent_pass(ur5e, res.path, ob, SAFETY - 1e-6)
    assert all(
        C.motion_free(ur5e, a, b, ob, SAFETY, 0.01, checker)[0] for a, b in itertools.pairwise(res.path)
    )


def test_the_same_seed_gives_the_same_path(ur5e, person_box_problem):
    q0, q1, ob = person_box_problem
    a = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, time_limit_s=2.0, seed=7)
    b = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, time_limit_s=2.0, seed=7)
    assert a.ok and b.ok
    np.testing.assert_array_equal(a.path, b.path)


def test_shortcutting_shortens(ur5e, person_box_problem):
    q0, q1, ob = person_box_problem
    raw = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, options=RRTOptions(shortcut_tries=0), seed=3)
    short = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, options=RRTOptions(shortcut_tries=64), seed=3)
    length = [float(np.linalg.norm(np.diff(r.path, axis=0), axis=1).sum()) for r in (raw, short)]
    assert raw.ok and short.ok and length[1] <= length[0] + 1e-9


def test_any_free_goal_will_do(ur5e, swing):
    q0, q1, ob = swing
    inside = q0.copy()
    inside[0] = np.pi / 2  # the arm through the sphere
    assert not C.FclChecker(ur5e).is_free(inside, ob, SAFETY)
    res = rrt_connect(ur5e, q0, np.stack([inside, q1]), ob, SAFETY, time_limit_s=2.0)
    assert res.ok and np.array_equal(res.goal, q1)


def _cage(robot, q, ob_free, gap=0.004):
    """Spheres all around the wrist and gripper capsules of q, ``gap`` beyond the safety distance."""
    segs = K.capsule_segments(robot, q)[0]
    spheres = []
    r = 0.03
    for k in (6, 7, 8, 9):
        a, b = segs[k]
        axis = (b - a) / np.linalg.norm(b - a)
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        dist = robot.capsule_radius[k] + SAFETY + gap + r
        for s in np.linspace(-0.3, 1.3, 9):
            for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
                c = a + s * (b - a) + dist * (np.cos(ang) * u + np.sin(ang) * v)
                spheres.append(make_obstacle(f"c{len(spheres)}", "sphere", c, radius=r))
    checker = C.FclChecker(robot)
    keep = [o for o in spheres if checker.is_free(q, [o], SAFETY) and checker.is_free(ob_free, [o], SAFETY)]
    return C.ObstacleSet.from_obstacles(keep)


def test_an_enclosed_goal_fails_cleanly(ur5e):
    q0 = np.asarray(ur5e.home_q, dtype=float)
    goal = np.array([0.8, -1.9, 2.0, -1.6, -1.57, 0.0])
    ob = _cage(ur5e, goal, q0)
    checker = C.FclChecker(ur5e)
    assert checker.is_free(goal, ob, SAFETY) and checker.is_free(q0, ob, SAFETY)
    res = rrt_connect(ur5e, q0, goal[None], ob, SAFETY, time_limit_s=0.3, seed=0)
    assert not res.ok and res.path is None and res.goal is None
    assert "no path" in res.reason and res.time_ms < 1000


def test_colliding_start_or_goals_fail_cleanly(ur5e, swing):
    q0, q1, ob = swing
    inside = q0.copy()
    inside[0] = np.pi / 2
    res = rrt_connect(ur5e, inside, q1[None], ob, SAFETY)
    assert not res.ok and "start" in res.reason
    res = rrt_connect(ur5e, q0, inside[None], ob, SAFETY)
    assert not res.ok and "goal" in res.reason
    res = rrt_connect(ur5e, q0, q1[None], ob, SAFETY, time_limit_s=1e-6)
    assert not res.ok and res.reason


def test_bad_inputs(ur5e, swing):
    q0, q1, ob = swing
    with pytest.raises(InvalidInput, match="time_limit_s"):
        rrt_connect(ur5e, q0, q1, ob, SAFETY, time_limit_s=0.0)
    with pytest.raises(InvalidInput, match="goals"):
        rrt_connect(ur5e, q0, np.zeros((1, 5)), ob, SAFETY)
    with pytest.raises(InvalidInput, match="q_start"):
        rrt_connect(ur5e, [np.nan] * 6, q1, ob, SAFETY)
    with pytest.raises(InvalidInput, match="safety"):
        rrt_connect(ur5e, q0, q1, ob, -1.0)
    with pytest.raises(InvalidInput, match="step_rad"):
        RRTOptions(step_rad=0.0)
