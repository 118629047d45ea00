"""Baselines of the comparison (Trac-IK, PRM*, RRT*, RRT-Connect) and the compare bench's scoring.

A coarse database (eta = 12 deg, zeta = 1 cm) built once; planner budgets of 50-100 ms.
"""

from __future__ import annotations

import itertools
import math
import sys

import numpy as np
import pytest

from benchmarks import compare
from benchmarks.baselines import (
    INSTALL_HINT,
    BaselineUnavailable,
    joint_change,
    missing_dependency,
    path_length,
)
from planner import collision as C
from planner import kinematics as K
from planner import omrm
from planner.database import build_database
from planner.errors import RobotModelError
from planner.obstacles import make_obstacle
from planner.scenarios import load_scenario

SAFETY = 0.02


@pytest.fixture(scope="module")
def db():
    return build_database("ur5e", step_deg=12.0, cell=0.01)


@pytest.fixture(scope="module")
def checker(db):
    return C.FclChecker(db.robot)


@pytest.fixture(scope="module")
def sim1():
    sc = load_scenario("paper-sim-1")
    return (
        np.array(sc.start_q),
        np.array(sc.goal),
        C.ObstacleSet.from_obstacles(sc.obstacles_at(0.0)),
    )


def _segments_free(db, checker, path, ob, safety=SAFETY):
    return all(
        C.motion_free(db.robot, a, b, ob, safety, 0.01, checker)[0] for a, b in itertools.pairwise(path)
    )


# --- metrics ---------------------------------------------------------------------------------


def test_joint_change_is_the_mean_absolute_change_without_wrapping():
    q0 = np.zeros(6)
    q1 = np.array([0.6, -0.6, 0.0, 0.0, 0.0, 2 * np.pi])
    assert joint_change(q0, q1) == pytest.approx((0.6 + 0.6 + 2 * np.pi) / 6)
    assert joint_change(q1, q0) == pytest.approx(joint_change(q0, q1))
    assert joint_change(q0, q0) == 0.0
    with pytest.raises(ValueError):
        joint_change(q0, np.zeros(5))


def test_path_length_sums_the_segments():
    P = np.zeros((3, 6))
    P[1, 0] = 3.0
    P[2, :2] = (3.0, 4.0)
    assert path_length(P) == pytest.approx(7.0)
    assert path_length(P[:1]) == 0.0


def test_every_method_is_scored_with_the_same_joint_change(db, checker, sim1):
    """Same final configuration, different methods and paths: the same joint change, different lengths."""
    q0, goal, ob = sim1
    res = omrm.reconfigure(db, q0, goal, ob)
    assert res.ok
    detour = np.stack([q0, q0 + np.array([0.3, 0, 0, 0, 0, 0]), res.q])
    scored = [
        compare.score(
            compare.Record(m, "s", 0, True, 1.0, q_final=res.q, path=path),
            db.robot,
            q0,
            goal,
            ob,
            checker,
            0.01,
        )
        for m, path in (("omrm", None), ("trac_ik", None), ("prm_star", detour), ("rrt_star", detour))
    ]
    for r in scored:
        assert r.joint_change == pytest.approx(joint_change(q0, res.q))
    # OMRM's own number is the same definition.
    assert scored[0].joint_change == pytest.approx(res.joint_change_mean_abs)
    assert scored[0].path_length == pytest.approx(np.linalg.norm(res.q - q0))
    assert scored[2].path_length > scored[0].path_length + 0.1


def test_path_contacts_finds_a_box_on_the_way_and_not_beside_it(db, checker):
    robot = db.robot
    q0 = np.array([0.0, -0.3, 0.0, -np.pi / 2, 0.0, 0.0])
    q1 = q0.copy()
    q1[0] = np.pi
    p = K.capsule_segments(robot, q0)[0, 5, 1]
    on_the_circle = make_obstacle("s", "sphere", [-p[1], p[0], p[2]], radius=0.08)
    far = make_obstacle("f", "sphere", [0.0, 0.0, 1.5], radius=0.05)
    hit = compare.path_contacts(robot, np.stack([q0, q1]), [on_the_circle], checker)
    assert hit.obstacle and not hit.self_or_plane
    assert hit.first_obstacle_t is not None and 0.2 < hit.first_obstacle_t < 0.8
    clear = compare.path_contacts(robot, np.stack([q0, q1]), [far], checker)
    assert not clear.obstacle


# --- Trac-IK -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tracik(db):
    pytest.importorskip("trac_ik")
    from benchmarks.baselines.trac_ik import TracIK

    # 50 ms instead of the 5 ms default: on a loaded shared machine the two solver threads can
    # miss 5 ms, and these tests are about the answers, not the speed.
    return TracIK(db.robot, timeout_s=0.05)


def test_trac_ik_reaches_the_goal_position_with_the_start_orientation(db, tracik, sim1, rng):
    robot = db.robot
    q0, goal, _ = sim1
    targets = [goal]
    # Targets a few cm from the start's tool point: reachable with the start orientation.
    targets += [K.tool_position(robot, q0)[0] + rng.uniform(-0.08, 0.08, 3) for _ in range(5)]
    R0 = K.tool_transform(robot, q0)[0, :3, :3]
    for x in targets:
        res = tracik.solve(q0, x)
        assert res.ok, res.reason
        T = K.tool_transform(robot, res.q)[0]  # independent FK (ours, not Trac-IK's)
        assert np.linalg.norm(T[:3, 3] - x) < 1e-4
        assert res.position_error == pytest.approx(np.linalg.norm(T[:3, 3] - x))
        angle = math.acos(np.clip((np.trace(R0.T @ T[:3, :3]) - 1) / 2, -1.0, 1.0))
        assert angle < 1e-3


def test_trac_ik_is_seeded(db, tracik, sim1):
    robot = db.robot
    q0, goal, _ = sim1
    answers = [tracik.solve(q0, goal).q for _ in range(5)]
    for a in answers[1:]:
        np.testing.assert_allclose(a, answers[0], atol=1e-4)  # KDL and NLopt race: equal to ~1e-5
    # Another seed for the same pose (a base turn of 2 pi lies inside the +-2 pi limits): the
    # answer follows the seed.
    other = q0.copy()
    other[0] -= 2 * np.pi
    R0 = K.tool_transform(robot, q0)[0, :3, :3]
    np.testing.assert_allclose(K.tool_transform(robot, other)[0, :3, :3], R0, atol=1e-12)
    b = tracik._ik.ik(goal, np.ascontiguousarray(R0), seed_jnt_values=other)
    assert b is not None
    assert abs(b[0] - answers[0][0]) > np.pi
    assert joint_change(other, b) < 1.0 and joint_change(q0, answers[0]) < 1.0


def test_trac_ik_ignores_obstacles_and_hits_the_box(db, tracik, checker, sim1):
    q0, goal, ob = sim1
    with_box = tracik.solve(q0, goal, ob)
    without = tracik.solve(q0, goal, None)
    np.testing.assert_allclose(with_box.q, without.q, atol=1e-4)
    # The scenario makes the body collision real: the answer overlaps the box.
    assert checker.distance(with_box.q, ob) < 0.0
    assert compare.path_contacts(db.robot, np.stack([q0, with_box.q]), ob, checker).obstacle


def test_trac_ik_rejects_a_wrong_link_name_instead_of_crashing(db):
    pytest.importorskip("trac_ik")
    from benchmarks.baselines.trac_ik import TracIK

    with pytest.raises(RobotModelError, match="joints"):
        TracIK(db.robot, tip="no_such_link")


# --- OMPL planners ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sampling():
    pytest.importorskip("ompl")
    from benchmarks.baselines import sampling as S

    return S


@pytest.fixture(scope="module")
def swing(db):
    """Stretched arm swinging half a turn about the base, a sphere on the swept circle."""
    q0 = np.array([0.0, -0.3, 0.0, -np.pi / 2, 0.0, 0.0])
    q1 = q0.copy()
    q1[0] = np.pi
    p = K.capsule_segments(db.robot, q0)[0, 5, 1]
    sphere = make_obstacle("s", "sphere", [-p[1], p[0], p[2]], radius=0.08)
    return q0, q1, C.ObstacleSet.from_obstacles([sphere])


def test_goal_configurations_reach_the_goal_free_and_nearest_first(db, checker, sampling, sim1):
    q0, goal, ob = sim1
    v = sampling.StateValidity(db.robot, ob, SAFETY)
    G = sampling.goal_configurations(db, q0, goal, v, count=10)
    assert G.shape == (10, 6)
    err = np.linalg.norm(K.tool_position(db.robot, G) - goal, axis=1)
    assert np.all(err <= db.tolerance + 1e-9)
    assert all(checker.is_free(g, ob, SAFETY) for g in G)
    np.testing.assert_array_equal(G[:, 5], q0[5])
    assert np.all(np.abs(G - q0) <= np.pi + 1e-9)
    rmse = np.sqrt(np.mean((G - q0) ** 2, axis=1))
    assert np.all(np.diff(rmse) >= -1e-12)
    # OMRM's literal answer is the first goal (same ranking, same collision rule).
    lit = omrm.reconfigure_literal(db, q0, goal, ob)
    np.testing.assert_allclose(G[0], lit.q, atol=1e-9)
    R = sampling.goal_configurations(db, q0, goal, v, count=10, order="random", rng=np.random.default_rng(1))
    assert R.shape == (10, 6) and np.sqrt(np.mean((R - q0) ** 2, axis=1)).mean() > rmse.mean()


def test_layered_and_fcl_validity_agree(db, sampling, sim1, rng):
    q0, _, ob = sim1
    a = sampling.StateValidity(db.robot, ob, SAFETY, mode="layered")
    b = sampling.StateValidity(db.robot, ob, SAFETY, mode="fcl")
    Q = np.concatenate([rng.uniform(-np.pi, np.pi, (150, 6)), q0 + rng.uniform(-0.4, 0.4, (150, 6))])
    va, vb = [a(q) for q in Q], [b(q) for q in Q]
    assert va == vb
    assert 0 < sum(va) < len(va)
    assert a.stats.fcl < b.stats.fcl == len(Q)
    np.testing.assert_array_equal(a.many(Q), np.array(vb))


def test_motion_check_agrees_with_motion_free(db, checker, sampling, sim1, rng):
    q0, _, ob = sim1
    v = sampling.StateValidity(db.robot, ob, SAFETY)
    m = sampling.MotionValidity(v)
    for _ in range(60):
        a = q0 + rng.uniform(-0.6, 0.6, 6)
        b = q0 + rng.uniform(-0.6, 0.6, 6)
        if not (v(a) and v(b)):
            continue
        exact = C.motion_free(db.robot, a, b, ob, SAFETY, 0.01, checker)[0]
        if m(a, b):
            assert exact
        elif exact:  # rejected by a coarse sample: that configuration really collides
            ts = np.linspace(0, 1, 10)[1:-1]
            assert any(not checker.is_free(a + t * (b - a), ob, SAFETY) for t in ts)
    assert m.stats.calls > 10 and m.rejected_coarse > 0


def test_rrt_connect_path_segments_are_collision_free(db, checker, sampling, swing):
    q0, q1, ob = swing
    assert not C.motion_free(db.robot, q0, q1, ob, SAFETY, checker=checker)[0]  # the straight way is blocked
    v = sampling.StateValidity(db.robot, ob, SAFETY)
    m = sampling.MotionValidity(v)
    res = sampling.solve_joint_space(
        q0,
        q1[None],
        v,
        m,
        lower=db.robot.lower,
        upper=db.robot.upper,
        planner="rrt_connect",
        time_limit_s=1.0,
    )
    assert res.ok, res.reason
    np.testing.assert_allclose(res.path[0], q0)
    np.testing.assert_allclose(res.path[-1], q1)
    assert _segments_free(db, checker, res.path, ob)


def test_bench_rrt_connect_goes_around_and_every_segment_is_free(db, checker, swing):
    pytest.importorskip("ompl")
    q0, q1, ob = swing
    # A problem whose goal is a position: the tool point of q1.
    p = compare.Problem("swing", 0, q0, K.tool_position(db.robot, q1)[0], ob, SAFETY)
    rec = compare._planner_runner(db, "rrt_connect", 1.0, 10, 0)(p, 0)
    assert rec.ok, rec.reason
    assert rec.first_solution_ms is not None and rec.first_solution_ms > 0
    np.testing.assert_allclose(rec.path[0], q0)
    assert np.linalg.norm(K.tool_position(db.robot, rec.path[-1])[0] - p.goal) <= db.tolerance
    assert _segments_free(db, checker, rec.path, ob)


@pytest.mark.timeout(60)  # PRM* with several goal states used to deadlock in the bindings
@pytest.mark.parametrize("planner", ["prm_star", "rrt_star"])
def test_optimal_planners_return_valid_paths_in_a_small_budget(db, checker, sampling, sim1, planner):
    q0, goal, ob = sim1
    v = sampling.StateValidity(db.robot, ob, SAFETY)
    m = sampling.MotionValidity(v)
    G = sampling.goal_configurations(db, q0, goal, v, count=5)
    kwargs = {"lower": db.robot.lower, "upper": db.robot.upper, "planner": planner}
    first = sampling.solve_joint_space(q0, G, v, m, time_limit_s=0.5, stop_at_first=True, **kwargs)
    assert first.ok, first.reason
    assert first.solve_ms < 400  # stopped at the first solution, well before the budget
    res = sampling.solve_joint_space(q0, G, v, m, time_limit_s=0.05, **kwargs)
    assert res.ok, res.reason
    assert res.solve_ms >= 45  # the optimal planners use their whole budget
    np.testing.assert_allclose(res.path[0], q0)
    assert any(np.allclose(res.path[-1], g) for g in G)
    assert res.goal_index is not None and np.allclose(res.path[-1], G[res.goal_index])
    assert _segments_free(db, checker, res.path, ob)
    assert not compare.path_contacts(db.robot, res.path, ob, checker).obstacle


def test_solve_rejects_invalid_goals_and_unknown_planners(db, sampling, swing):
    from planner.errors import InvalidInput

    q0, _, ob = swing
    v = sampling.StateValidity(db.robot, ob, SAFETY)
    outside_limits = q0 + 100.0
    res = sampling.solve_joint_space(
        q0, outside_limits[None], v, None, lower=db.robot.lower, upper=db.robot.upper
    )
    assert not res.ok and "goal" in res.reason
    with pytest.raises(InvalidInput, match="planner"):
        sampling.solve_joint_space(
            q0, q0[None], v, None, lower=db.robot.lower, upper=db.robot.upper, planner="est"
        )


# --- missing dependencies ---------------------------------------------------------------------------


def test_missing_dependency_names_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "ompl", None)  # makes ``import ompl`` raise ImportError
    monkeypatch.setitem(sys.modules, "trac_ik", None)
    for module in ("ompl", "trac_ik"):
        reason = missing_dependency(module)
        assert reason is not None and INSTALL_HINT in reason
    assert missing_dependency("numpy") is None


def test_missing_trac_ik_raises_baseline_unavailable(db, monkeypatch):
    monkeypatch.setitem(sys.modules, "trac_ik", None)
    from benchmarks.baselines.trac_ik import TracIK

    with pytest.raises(BaselineUnavailable, match="hybrid-planner\\[bench\\]"):
        TracIK(db.robot)


def test_bench_skips_methods_without_their_dependency(db, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ompl", None)
    monkeypatch.setitem(sys.modules, "trac_ik", None)
    out = compare.run(
        quick=True,
        runs=1,
        database=db,
        scenarios=["paper-sim-1"],
        methods=["omrm", "trac_ik", "prm_star", "rrt_connect"],
        warmup=False,
    )
    for m in ("trac_ik", "prm_star", "rrt_connect"):
        assert INSTALL_HINT in out["methods"][m]["skipped"]
    assert out["methods"]["omrm"]["runs"] == 1 and out["methods"]["omrm"]["success_rate"] == 1.0
    err = capsys.readouterr().err
    assert "skipping prm_star" in err and INSTALL_HINT in err


# --- the bench ------------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_compare_smoke_run_writes_json_shape_and_markdown(db, tmp_path):
    pytest.importorskip("ompl")
    pytest.importorskip("trac_ik")
    md = tmp_path / "RESULTS.md"
    out = compare.run(
        quick=True,
        runs=1,
        database=db,
        scenarios=["paper-sim-1"],
        methods=list(compare.MAIN_METHODS),
        budget_s=0.05,
        markdown=str(md),
    )
    assert out["suite"] == "compare"
    assert list(out["methods"]) == list(compare.MAIN_METHODS)
    for key in (
        "time_ms_mean",
        "time_ms_std",
        "joint_change_rad_mean",
        "joint_change_rad_std",
        "collisions",
        "success_rate",
        "position_error_m_mean",
        "joint_path_length_rad_mean",
    ):
        assert all(key in s for s in out["methods"].values()), key
    for key in ("prm_star", "rrt_star", "rrt_connect"):
        assert out["methods"][key]["first_solution_ms_mean"] is not None
    assert out["methods"]["omrm"]["collisions"] == 0
    # Trac-IK ignores the box, and the box is in the way: every solution it finds collides (on a
    # loaded machine its time budget may end the one run without a solution)
    trac = out["methods"]["trac_ik"]
    assert trac["collisions"] == round(trac["success_rate"] * 1)
    assert {"cpu", "cores", "python", "versions", "date"} <= set(out["machine"])
    assert out["paper"]["methods"]["omrm"]["time_ms_mean"] == 7.415
    text = md.read_text()
    assert "| method | time ms mean ± std" in text and "Table I" in text and "7.415" in text
    assert out["machine"]["date"] in text
