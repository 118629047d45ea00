"""Collision-aware refinement (planner.refine) on the cases plain DLS refinement gets wrong."""

from __future__ import annotations

import numpy as np
import pytest

from planner import collision as C
from planner import kinematics as K
from planner import omrm as O
from planner import refine as RF
from planner.geometry import segment_segment
from planner.obstacles import make_obstacle

X0 = np.array([0.42, 0.10, 0.26])
D_S = 0.02


@pytest.fixture(scope="module")
def db(coarse_db):
    return coarse_db


@pytest.fixture(scope="module")
def checker(db):
    return C.FclChecker(db.robot)


@pytest.fixture(scope="module")
def edge_cases(db, checker, q_start):
    """Scenes where the lowest-RMSE free candidate's plain DLS refinement collides (seeded).

    An obstacle (box, sphere or capsule) near the body of the start's configuration family
    at a random target; kept when the literal answer is FCL-free but plain DLS from it is not:
    the cases where the old all-or-nothing refinement fell back to the unrefined answer.
    """
    rng = np.random.default_rng(2024)
    raw_opts = O.OMRMOptions(refine=False, transition_check=False)
    out = []
    for _ in range(3000):
        target = X0 + rng.uniform(-0.12, 0.12, 3)
        naive, _ = O.refine_configuration(db.robot, q_start, target, iters=20)
        S = K.capsule_segments(db.robot, naive)[0]
        k = rng.integers(2, 8)
        anchor = S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0]) + rng.uniform(-0.1, 0.1, 3)
        kind = ("box", "sphere", "capsule")[rng.integers(0, 3)]
        ob = make_obstacle(
            "o",
            kind,
            anchor,
            rng.normal(size=4),
            size=[0.3, 0.1, 0.1] if kind == "box" else None,
            radius=None if kind == "box" else 0.06,
            length=0.3 if kind == "capsule" else None,
        )
        if ob.distance(target[None])[0] < 0.05 or not checker.is_free(q_start, [ob], D_S + 0.005):
            continue
        raw = O.reconfigure(db, q_start, target, [ob], raw_opts, checker)
        if not raw.ok:
            continue
        plain, _ = O.refine_configuration(db.robot, np.array(raw.q), target)
        if checker.is_free(plain, [ob], D_S):
            continue
        out.append((target, ob, np.array(raw.q), raw.position_error))
        if len(out) == 6:
            break
    assert len(out) == 6, "the seeded search should find six edge cases"
    return out


def test_refinement_is_precise_and_free_where_plain_dls_collides(db, checker, edge_cases):
    good = 0
    for target, ob, q_raw, raw_error in edge_cases:
        assert raw_error > 1e-3  # the database answer alone is not precise
        q, err, clear, _, _ = RF.refine_clear(
            db.robot, q_raw, target, C.ObstacleSet.from_obstacles([ob]), D_S
        )
        assert err == pytest.approx(np.linalg.norm(K.tool_position(db.robot, q)[0] - target), abs=1e-12)
        assert q[5] == q_raw[5]  # theta6 is kept
        if clear:  # a claim of the conservative layer: FCL must agree
            assert checker.is_free(q, [ob], D_S)
        if clear and err < 1e-3:
            good += 1
    assert good >= 5  # plain DLS gets none of these


def test_omrm_answers_refined_and_free_on_the_edge_cases(db, checker, q_start, edge_cases):
    """With refinement on, OMRM answers these refined below 1 mm (the next-ranked candidate
    when a candidate cannot be refined), FCL-free, with an independently checked transition."""
    for target, ob, _, _ in edge_cases:
        res = O.reconfigure(db, q_start, target, [ob], None, checker)
        assert res.ok, res.reason
        assert res.refined and res.position_error < 1e-3
        assert np.linalg.norm(K.tool_position(db.robot, res.q)[0] - target) < 1e-3
        assert checker.is_free(res.q, [ob], D_S)
        for t in C.motion_samples(db.robot, q_start, res.q, 0.005):
            assert checker.is_free(q_start + t * (res.q - q_start), [ob], D_S - 0.005)


def test_without_obstacles_it_is_plain_dls(db, q_start, rng):
    """Far from everything (and within a database error of the start), the steps are plain DLS."""
    for _ in range(5):
        target = X0 + rng.uniform(-0.008, 0.008, 3)
        q_plain, e_plain = O.refine_configuration(db.robot, q_start, target, tol_m=1e-6, iters=20)
        none = C.ObstacleSet.from_obstacles([])
        q, err, clear, _, _ = RF.refine_clear(db.robot, q_start, target, none, D_S, tol_m=1e-6)
        assert clear and err < 1e-6 and e_plain < 1e-6
        np.testing.assert_allclose(q, q_plain, atol=1e-7)


def test_constraint_values_match_the_conservative_layer(db, q_start, rng):
    """The constraints are layer (a)'s clearance minus d_s, the self-pair capsule distances and
    the heights above the plane, cross-checked against the collision module."""
    robot = db.robot
    ra = C.robot_arrays(robot)
    K_, M = robot.n_capsules, 2
    for _ in range(5):
        q = q_start + rng.uniform(-0.3, 0.3, 6)
        S = K.capsule_segments(robot, q)[0]
        obs = C.ObstacleSet.from_obstacles(
            [
                make_obstacle(
                    "b",
                    "box",
                    S[5].mean(axis=0) + np.array([0.1, 0.05, 0.0]),
                    rng.normal(size=4),
                    size=[0.2, 0.1, 0.1],
                ),
                make_obstacle("s", "sphere", S[7].mean(axis=0) + np.array([0.0, 0.1, 0.05]), radius=0.04),
            ]
        )
        values = np.array(
            [
                RF._constraint(
                    c,
                    S,
                    ra.radius,
                    ra.plane_checked,
                    robot.mounting_plane_z,
                    ra.self_pairs,
                    obs.packed,
                    D_S,
                    np.inf,
                )
                for c in range(K_ * M + len(ra.self_pairs) + K_)
            ]
        )
        clearance = C.min_clearance(robot, S[None], obs)[0]
        assert values[: K_ * M].min() == pytest.approx(clearance - D_S, abs=1e-9)
        for p, (u, v) in enumerate(ra.self_pairs):
            d = segment_segment(*S[u, 0], *S[u, 1], *S[v, 0], *S[v, 1]) - ra.radius[u] - ra.radius[v]
            assert values[K_ * M + p] == pytest.approx(d, abs=1e-12)
        heights = values[K_ * M + len(ra.self_pairs) :]
        expected = S[:, :, 2].min(axis=1) - ra.radius - robot.mounting_plane_z
        np.testing.assert_allclose(heights[ra.plane_checked], expected[ra.plane_checked], atol=1e-12)
        assert np.all(np.isinf(heights[~ra.plane_checked]))
        # All at once (what each refinement step evaluates): the same numbers, bit for bit, and
        # with a finite cutoff every value is exact below it and a lower bound above it.
        for cutoff in (np.inf, 0.02):
            every = np.empty_like(values)
            args = (
                S,
                ra.radius,
                ra.plane_checked,
                robot.mounting_plane_z,
                ra.self_pairs,
                obs.packed,
                D_S,
                cutoff,
            )
            RF._constraints_all(*args, every)
            one = np.array([RF._constraint(c, *args) for c in range(len(values))])
            assert every.tobytes() == one.tobytes()
            assert np.all((every == values) | ((every >= cutoff) & (every <= values + 1e-12)))


@pytest.mark.parametrize("kind", ["box", "capsule", "sphere"])
def test_margin_never_exceeds_the_fcl_clearance(db, checker, q_start, kind):
    """The margin refine_clear reports (OMRM skips FCL when it is >= TOL_M) is a lower bound of
    the FCL clearance above d_s at the returned configuration, capped at ACTIVATION_M."""
    rng = np.random.default_rng(11)
    robot, proved = db.robot, 0
    for _ in range(150):
        q = q_start + rng.uniform(-0.6, 0.6, 6)
        S = K.capsule_segments(robot, q)[0]
        k = rng.integers(len(S))
        centre = S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0]) + rng.uniform(-0.15, 0.15, 3)
        size = {"box": {"size": rng.uniform(0.03, 0.3, 3)}, "sphere": {"radius": 0.05}}.get(
            kind, {"radius": 0.05, "length": 0.3}
        )
        ob = make_obstacle("o", kind, centre, rng.normal(size=4), **size)
        x = K.tool_position(robot, q)[0]
        q_out, _, clear, steps, margin = RF.refine_clear(
            robot, q, x, C.ObstacleSet.from_obstacles([ob]), D_S, iters=0
        )
        assert steps == 0 and np.array_equal(q_out, q)
        assert margin <= RF.ACTIVATION_M
        d = checker.distance(q, [ob])  # -1 when in contact
        assert margin < 0.0 if d < 0.0 else margin <= d - D_S + 1e-9
        if clear and margin >= C.TOL_M:
            proved += 1
            assert checker.is_free(q, [ob], D_S)
    assert proved >= 3


def test_pseudo_inverse_steps_are_numpys_eq5_iteration(db):
    """The compiled eq. 5 steps equal numpy's pinv of kinematics.jacobian, step for step."""
    robot = db.robot
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(-3.0, 3.0, 6)
        x = K.tool_position(robot, q)[0] + rng.uniform(-0.03, 0.03, 3)
        iters = int(rng.integers(1, 5))
        expected = q.copy()
        for _ in range(iters):
            err = x - K.tool_position(robot, expected)[0]
            if np.linalg.norm(err) < 1e-5:
                break
            expected = expected + np.linalg.pinv(K.jacobian(robot, expected)[0]) @ err
        got = RF.pseudo_inverse_steps(robot, q, x, iters, 1e-5)
        np.testing.assert_allclose(got, expected, atol=1e-11)


def test_flange_det_matches_the_numpy_flange_jacobian(db, rng):
    robot = db.robot
    for _ in range(20):
        q = rng.uniform(robot.lower, robot.upper)
        expected = abs(np.linalg.det(K.flange_jacobian(robot, q)[0]))
        assert RF.flange_det(robot, q) == pytest.approx(expected, rel=1e-9, abs=1e-15)


def test_minimize_joint_change_stays_on_target_regular_and_clear(db, q_start, rng):
    """Each result keeps the tool point, the limits, |det J| and layer (a)'s clearance, and is
    never farther from q_ref than the start; without obstacles it moves (3 free dimensions)."""
    robot, none = db.robot, C.ObstacleSet.from_obstacles([])
    moved = 0
    for _ in range(10):
        target = K.tool_position(robot, q_start)[0] + rng.uniform(-0.1, 0.1, 3)
        q0, err0 = O.refine_configuration(
            robot, q_start + rng.uniform(-0.4, 0.4, 6), target, tol_m=1e-7, iters=30
        )
        if err0 > 1e-6 or RF.flange_det(robot, q0) < robot.singularity_det_min:
            continue
        q, err, steps = RF.minimize_joint_change(robot, q0, q_start, target, none, D_S)
        assert np.linalg.norm(K.tool_position(robot, q)[0] - target) == pytest.approx(err, abs=1e-12)
        assert err < 1e-4
        assert np.sum((q - q_start) ** 2) <= np.sum((q0 - q_start) ** 2)
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        assert abs(np.linalg.det(K.flange_jacobian(robot, q)[0])) >= robot.singularity_det_min
        if steps:  # a kept step is clear (q0 itself may not be)
            assert C.clearance_state(robot, q, none, D_S)[1] is False  # no self or plane contact
        moved += steps > 0
    assert moved > 0
