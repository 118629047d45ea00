"""The OMPL fallback: finds a way around where the straight joint motion collides, fails cleanly."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner import collision as C
from planner import fallback as FB
from planner import kinematics as K
from planner.database import build_database
from planner.errors import InvalidInput
from planner.obstacles import make_obstacle

SAFETY = 0.02


@pytest.fixture(scope="module")
def db():
    return build_database("ur5e", step_deg=15.0, cell=0.02)


@pytest.fixture(scope="module")
def checker(db):
    return C.FclChecker(db.robot)


@pytest.fixture(scope="module")
def swing(db):
    """Stretched arm swinging half a turn about the base, a sphere on the swept circle."""
    q0 = np.array([0.0, -0.3, 0.0, -np.pi / 2, 0.0, 0.0])
    q1 = q0.copy()
    q1[0] = np.pi
    p = K.capsule_segments(db.robot, q0)[0, 5, 1]
    sphere = make_obstacle("s", "sphere", [-p[1], p[0], p[2]], radius=0.08)
    return q0, q1, C.ObstacleSet.from_obstacles([sphere])


def _validity(db, ob, checker):
    def is_valid(q):
        return checker.is_free(q, ob, SAFETY)

    return is_valid


def _path_is_free(db, checker, path, ob):
    for a, b in itertools.pairwise(path):
        for t in C.motion_samples(db.robot, a, b, 0.005):
            assert checker.is_free(a + t * (b - a), ob, SAFETY - 0.005)


def test_finds_a_path_where_the_straight_motion_collides(db, checker, swing):
    q0, q1, ob = swing
    assert checker.is_free(q0, ob, SAFETY) and checker.is_free(q1, ob, SAFETY)
    assert not C.motion_free(db.robot, q0, q1, ob, SAFETY, checker=checker)[0]
    res = FB.plan_joint_path(
        q0,
        q1[None],
        _validity(db, ob, checker),
        lower=db.robot.lower,
        upper=db.robot.upper,
        time_limit_s=5.0,
        motion_check=lambda a, b: C.motion_free(db.robot, a, b, ob, SAFETY, checker=checker)[0],
        seed=1,
    )
    assert res.ok, res.reason
    assert res.path.shape[1] == 6 and len(res.path) >= 3  # it had to leave the straight line
    np.testing.assert_allclose(res.path[0], q0)
    np.testing.assert_allclose(res.path[-1], q1)
    _path_is_free(db, checker, res.path, ob)


def test_plan_to_target_reaches_the_target(db, checker, swing):
    q0, q1, ob = swing
    target = K.tool_position(db.robot, q1)[0]
    res = FB.plan_to_target(db, q0, target, ob, safety=SAFETY, time_limit_s=5.0, checker=checker, seed=2)
    assert res.ok, res.reason
    assert np.linalg.norm(K.tool_position(db.robot, res.path[-1])[0] - target) <= db.tolerance + 1e-9
    assert res.path[-1][5] == q0[5]
    _path_is_free(db, checker, res.path, ob)


def test_goal_inside_an_obstacle_fails_cleanly(db, checker, swing):
    q0, q1, _ = swing
    target = K.tool_position(db.robot, q1)[0]
    blob = C.ObstacleSet.from_obstacles([make_obstacle("blob", "sphere", target, radius=0.1)])
    res = FB.plan_to_target(db, q0, target, blob, time_limit_s=0.005, checker=checker)
    assert not res.ok and res.path is None and "no collision-free goal" in res.reason
    res = FB.plan_joint_path(
        q0,
        q1[None],
        _validity(db, blob, checker),
        lower=db.robot.lower,
        upper=db.robot.upper,
        time_limit_s=0.005,
    )
    assert not res.ok and "goal" in res.reason
    assert res.time_ms < 1000


def test_tiny_budget_on_a_hard_problem_fails_cleanly(db, checker, swing):
    q0, q1, ob = swing
    res = FB.plan_joint_path(
        q0,
        q1[None],
        _validity(db, ob, checker),
        lower=db.robot.lower,
        upper=db.robot.upper,
        time_limit_s=1e-4,
        seed=3,
    )
    assert not res.ok and res.reason and res.path is None


def test_bad_inputs(db, swing):
    q0, q1, ob = swing
    with pytest.raises(InvalidInput, match="time_limit_s"):
        FB.plan_joint_path(
            q0, q1[None], lambda q: True, lower=db.robot.lower, upper=db.robot.upper, time_limit_s=0
        )
    with pytest.raises(InvalidInput, match="goals"):
        FB.plan_joint_path(q0, np.zeros((1, 5)), lambda q: True, lower=db.robot.lower, upper=db.robot.upper)
    with pytest.raises(InvalidInput, match="safety distance"):
        FB.plan_to_target(db, q0, [0.4, 0.1, 0.3], ob, safety=-1.0)
    with pytest.raises(InvalidInput, match="target must be finite"):
        FB.plan_to_target(db, q0, [np.nan, 0.1, 0.3], ob)


def test_reconfigure_or_plan_hands_a_budget_stop_to_the_fallback(db, checker, swing):
    """A bound that ends OMRM's search before it decided a free candidate is no "none free":
    the fallback plans to the nearest free candidates and its verified path's end answers."""
    from planner import omrm as O

    q0, q1, ob = swing
    target = K.tool_position(db.robot, q1)[0]
    cut = O.OMRMOptions(safety_distance=SAFETY, hard_budget_ms=1e-6)
    out = FB.reconfigure_or_plan(db, q0, target, ob, cut, time_limit_s=5.0, checker=checker, seed=2)
    assert out.omrm.failure == "budget" and out.omrm.fallback_tried and out.omrm.counts()["fallback_tried"]
    assert out.fallback is not None and out.fallback.ok and out.path is not None and out.q is not None
    np.testing.assert_array_equal(out.q, out.path[-1])
    assert np.linalg.norm(K.tool_position(db.robot, out.q)[0] - target) <= db.tolerance + 1e-9
    _path_is_free(db, checker, out.path, ob)

    full = FB.reconfigure_or_plan(db, q0, target, ob, cut.complete(), checker=checker)
    assert full.omrm.ok and full.fallback is None and full.path is None
    np.testing.assert_array_equal(full.q, full.omrm.q)
    blob = C.ObstacleSet.from_obstacles([make_obstacle("blob", "sphere", target, radius=0.1)])
    none = FB.reconfigure_or_plan(db, q0, target, blob, cut.complete(), checker=checker)
    assert none.omrm.failure == "none_free" and none.fallback is None and none.q is None
    failed = FB.reconfigure_or_plan(db, q0, target, ob, cut, time_limit_s=1e-4, checker=checker)
    assert failed.omrm.fallback_tried and failed.q is None and "fallback:" in str(failed.omrm.reason)
