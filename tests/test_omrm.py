"""OMRM (Algorithm 1) cross-checked against a brute-force FCL loop over every candidate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner import collision as C
from planner import kinematics as K
from planner import omrm as O
from planner.errors import InvalidInput, InvalidObstacle, StartInCollision
from planner.obstacles import make_obstacle
from planner.omrm.ranking import _adjust_rows, _rmse_kernel

X0 = np.array([0.42, 0.10, 0.26])


@pytest.fixture(scope="module")
def db(coarse_db):
    return coarse_db


@pytest.fixture(scope="module")
def checker(db):
    return C.FclChecker(db.robot)


def _scenes(db, q_start, n, seed):
    """Targets near X0 with a box (and sometimes a capsule arm) near the body of the start's
    configuration family moved to the target; the start itself kept free. Seeded."""
    checker = C.FclChecker(db.robot)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        target = X0 + rng.uniform(-0.12, 0.12, 3)
        naive, _ = O.refine_configuration(db.robot, q_start, target, iters=20)  # the start's family
        S = K.capsule_segments(db.robot, naive)[0]
        k = rng.integers(2, 8)
        anchor = S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0]) + rng.uniform(-0.2, 0.2, 3)
        box = make_obstacle("box", "box", anchor, rng.normal(size=4), size=[0.3, 0.1, 0.1])
        arm = make_obstacle(
            "arm", "capsule", anchor + rng.uniform(-0.2, 0.2, 3), rng.normal(size=4), radius=0.05, length=0.3
        )
        obstacles = [box, arm] if rng.uniform() < 0.5 else [box]
        if box.distance(target[None])[0] > 0.05 and checker.is_free(q_start, obstacles, 0.025):
            out.append((target, obstacles))
    return out


def brute_force(db, checker, q_current, target, obstacles, safety):
    """The literal algorithm written out independently: every candidate through FCL."""
    robot = db.robot
    cands = db.query(target)
    best = None
    for i in range(len(cands)):
        q = np.empty(6)
        for j in range(5):
            d = (cands.q[i, j] - q_current[j] + np.pi) % (2 * np.pi) - np.pi
            v = q_current[j] + d
            if v > robot.upper[j]:
                v -= 2 * np.pi
            if v < robot.lower[j]:
                v += 2 * np.pi
            q[j] = v
        q[5] = q_current[5]
        key = (float(np.sqrt(np.mean((q - q_current) ** 2))), i)
        if best is not None and key >= best[0]:
            continue
        if checker.is_free(q, obstacles, safety):
            best = (key, q)
    return None if best is None else best[1]


@pytest.mark.parametrize("k", [1, 17, 64, 65, 200])
def test_selection_is_the_stable_ranking(k):
    rng = np.random.default_rng(3)
    key = rng.integers(0, 20, 500).astype(float)  # many ties
    key[rng.integers(0, 500, 30)] = np.inf
    order = []
    prev = (-np.inf, -1)
    while True:
        b = O.select_next(key, prev[0], prev[1], k)
        if b.size == 0:
            break
        order.extend(b.tolist())
        prev = (key[b[-1]], b[-1])
    expected = [i for i in np.argsort(key, kind="stable") if np.isfinite(key[i])]
    assert order == expected


def test_rmse_kernel_matches_numpy(db, q_start, rng):
    cands = db.query(X0 + 0.05)
    q_cur = q_start + rng.uniform(-5, 5, 6)
    q_cur = np.clip(q_cur, -6.0, 6.0)
    rmse = _rmse_kernel(np.ascontiguousarray(cands.q), q_cur, db.robot.lower, db.robot.upper)
    Q = _adjust_rows(
        np.ascontiguousarray(cands.q), np.arange(len(cands)), q_cur, db.robot.lower, db.robot.upper
    )
    assert np.all(Q >= db.robot.lower) and np.all(Q <= db.robot.upper)
    assert np.all(np.abs(Q[:, :5] - q_cur[:5]) <= np.pi + 1e-9 + (np.abs(q_cur[:5]) > np.pi) * np.pi)
    np.testing.assert_allclose(np.cos(Q[:, :5]), np.cos(cands.q), atol=1e-9)  # 2 pi-equivalent
    np.testing.assert_allclose(rmse, np.sqrt(np.mean((Q - q_cur) ** 2, axis=1)), atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_compact_rmse_is_the_rmse_of_the_built_angles_bit_for_bit(db, q_start, seed):
    """OMRM ranks from the database's packed indices; its keys must be exactly the literal's,
    also for current configurations near the joint limits (where angles are not simply wrapped)."""
    from planner.omrm.ranking import _rmse_compact_top

    rng = np.random.default_rng(seed)
    cands = db.query(X0 + rng.uniform(-0.1, 0.1, 3))
    q_cur = (
        np.clip(q_start + rng.uniform(-6, 6, 6), -6.2, 6.2) if seed % 2 else q_start + rng.uniform(-1, 1, 6)
    )
    j = cands.joints
    key, top = _rmse_compact_top(
        cands.index, j.words, j.psi, j.grid, j.phi, q_cur, db.robot.lower, db.robot.upper, 16
    )
    expected = _rmse_kernel(np.ascontiguousarray(cands.q), q_cur, db.robot.lower, db.robot.upper)
    assert key.tobytes() == expected.tobytes()
    assert top.tolist() == [i for i in np.argsort(expected, kind="stable") if np.isfinite(expected[i])][:16]


@pytest.mark.parametrize("seed", range(6))
def test_fast_equals_literal_equals_brute_force(db, checker, q_start, seed):
    opts = O.OMRMOptions(refine=False, transition_check=False)
    for target, obstacles in _scenes(db, q_start, 3, seed):
        fast = O.reconfigure(db, q_start, target, obstacles, opts, checker)
        lit = O.reconfigure_literal(db, q_start, target, obstacles, opts, checker)
        ref = brute_force(db, checker, q_start, target, obstacles, opts.safety_distance)
        assert fast.ok == lit.ok == (ref is not None)
        if ref is not None:
            np.testing.assert_allclose(fast.q, ref, atol=1e-12)
            np.testing.assert_allclose(lit.q, ref, atol=1e-12)
            assert fast.rank == lit.rank


def test_batch_size_does_not_change_the_answer(db, checker, q_start):
    target, obstacles = _scenes(db, q_start, 1, 11)[0]
    answers = [
        O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(batch=b, refine=False), checker).q
        for b in (1, 7, 48, 100_000)
    ]
    for a in answers[1:]:
        assert (a is None and answers[0] is None) or np.array_equal(a, answers[0])


@pytest.mark.parametrize("seed", range(4))
def test_default_result_is_free_refined_and_keeps_theta6(db, checker, q_start, seed):
    for target, obstacles in _scenes(db, q_start, 3, 100 + seed):
        res = O.reconfigure(db, q_start, target, obstacles, checker=checker)
        if not res.ok:
            assert res.reason
            continue
        assert checker.is_free(res.q, obstacles, 0.02)
        assert res.q[5] == q_start[5]
        err = np.linalg.norm(K.tool_position(db.robot, res.q)[0] - target)
        assert err == pytest.approx(res.position_error, abs=1e-9)
        if res.refined:
            assert err < 1e-3
        _assert_transition_free(checker, db.robot, q_start, res, obstacles)
        assert set(res.timings_ms) == set(O.STAGES)


def _motion_free_by_fcl(checker, robot, q0, q1, obstacles) -> bool:
    """The straight motion q0 -> q1, checked independently: FCL on samples 5 mm apart."""
    return all(
        checker.is_free(q0 + t * (q1 - q0), obstacles, 0.02 - 0.005)
        for t in C.motion_samples(robot, q0, q1, 0.005)
    )


def _assert_transition_free(checker, robot, q_start, res, obstacles) -> None:
    path = [q_start] if res.via is None else [q_start, np.asarray(res.via)]
    for a, b in zip(path, [*path[1:], res.q], strict=True):
        assert _motion_free_by_fcl(checker, robot, a, b, obstacles)


def test_via_the_unrefined_candidate_when_the_straight_motion_collides(db, checker, q_start):
    """When the straight motion to the refined configuration collides but the one to the
    unrefined candidate does not, the answer passes through the candidate: both legs free,
    the end refined; without ``via_unrefined`` the same scene gets another answer."""
    vias = 0
    for seed in range(1000, 1012):
        for target, obstacles in _scenes(db, q_start, 5, seed):
            res = O.reconfigure(db, q_start, target, obstacles, checker=checker)
            if not res.ok or res.via is None:
                continue
            vias += 1
            assert res.refined and res.position_error < 1e-3
            assert checker.is_free(res.q, obstacles, 0.02)
            assert not C.motion_free(db.robot, q_start, res.q, obstacles, 0.02, checker=checker)[0]
            _assert_transition_free(checker, db.robot, q_start, res, obstacles)
            direct = O.reconfigure(
                db, q_start, target, obstacles, O.OMRMOptions(via_unrefined=False), checker
            )
            assert direct.via is None
            assert not (direct.ok and np.array_equal(direct.q, res.q))
    assert vias >= 1


def test_refinement_brings_error_below_a_millimetre(db, checker, q_start):
    errors = []
    for target, _ in _scenes(db, q_start, 6, 7):
        res = O.reconfigure(db, q_start, target, [], O.OMRMOptions(transition_check=False), checker)
        assert res.ok and res.refined
        errors.append(res.position_error)
        raw = O.reconfigure(
            db, q_start, target, [], O.OMRMOptions(refine=False, transition_check=False), checker
        )
        assert raw.position_error <= db.tolerance + 1e-12
    assert max(errors) < 1e-3


def test_orientation_cone_is_respected(db, checker, q_start):
    axis = np.array([0.0, 0.0, -1.0])
    opts = O.OMRMOptions(
        cone_axis=tuple(axis), cone_angle_rad=np.deg2rad(30), refine=False, transition_check=False
    )
    for target, obstacles in _scenes(db, q_start, 4, 21):
        res = O.reconfigure(db, q_start, target, obstacles, opts, checker)
        if res.ok:
            tool_z = K.tool_transform(db.robot, res.q)[0, :3, 2]
            assert tool_z @ axis >= np.cos(np.deg2rad(30)) - 1e-9
            # and it is the lowest-RMSE free candidate inside the cone
            free_any = O.reconfigure(
                db,
                q_start,
                target,
                obstacles,
                dataclasses.replace(opts, cone_axis=None, cone_angle_rad=None),
                checker,
            )
            assert free_any.ok and free_any.joint_change_rmse <= res.joint_change_rmse + 1e-12
        refined = O.reconfigure(
            db, q_start, target, obstacles, dataclasses.replace(opts, refine=True), checker
        )
        if refined.ok:  # the refinement's null-space motion must not leave the cone
            tool_z = K.tool_transform(db.robot, refined.q)[0, :3, 2]
            assert tool_z @ axis >= np.cos(np.deg2rad(30)) - 1e-9


def test_structured_failure_when_every_candidate_collides(db, checker, q_start):
    target = X0 + np.array([0.0, -0.25, 0.0])
    blob = make_obstacle("blob", "sphere", target, radius=0.12)  # swallows the gripper wherever it comes from
    assert checker.is_free(q_start, [blob], 0.02)
    for fn in (O.reconfigure, O.reconfigure_literal):
        res = fn(db, q_start, target, [blob], None, checker)
        assert not res.ok and res.q is None
        assert "collide" in res.reason
        assert res.candidates > 0


def test_unreachable_target_is_a_structured_failure(db, q_start):
    res = O.reconfigure(db, q_start, [3.0, 0.0, 0.2], [])
    assert not res.ok and "no database candidates" in res.reason and res.candidates == 0


def test_start_in_collision(db, checker, q_start):
    S = K.capsule_segments(db.robot, q_start)[0]
    on_forearm = make_obstacle("s", "sphere", S[5].mean(axis=0), radius=0.05)
    target = X0 + np.array([0.0, 0.03, 0.0])
    with pytest.raises(StartInCollision, match="collides"):
        O.reconfigure(db, q_start, target, [on_forearm], O.OMRMOptions(verify_start=True), checker)
    res = O.reconfigure(db, q_start, target, [on_forearm], O.OMRMOptions(), checker)
    assert not res.ok and "touches an obstacle" in res.reason


def test_bad_inputs(db, q_start):
    with pytest.raises(InvalidInput, match="target must be finite"):
        O.reconfigure(db, q_start, [np.nan, 0.1, 0.2], [])
    with pytest.raises(InvalidInput, match=r"q_current must have shape \(6,\)"):
        O.reconfigure(db, q_start[:5], X0, [])
    with pytest.raises(InvalidInput, match="target must have shape"):
        O.reconfigure(db, q_start, [0.1, 0.2], [])
    with pytest.raises(InvalidInput, match="safety distance"):
        O.OMRMOptions(safety_distance=-0.01)
    with pytest.raises(InvalidInput, match="cone_axis and cone_angle_rad"):
        O.OMRMOptions(cone_axis=(0.0, 0.0, 1.0))
    with pytest.raises(InvalidInput, match="batch"):
        O.OMRMOptions(batch=0)
    with pytest.raises(InvalidObstacle, match="size"):
        make_obstacle("b", "box", X0, size=[0.1, -0.1, 0.1])
    box = make_obstacle("b", "box", X0 + 0.3, size=[0.1, 0.1, 0.1])
    flat = dataclasses.replace(box, size=np.array([0.1, 0.0, 0.1]))
    with pytest.raises(InvalidObstacle, match=r"size\[1\]"):
        O.reconfigure(db, q_start, X0, [flat])


def test_require_refined_answers_within_a_millimetre(db, checker, q_start):
    opts = O.OMRMOptions(require_refined=True)
    n_ok = 0
    for target, obstacles in _scenes(db, q_start, 6, 300):
        res = O.reconfigure(db, q_start, target, obstacles, opts, checker)
        if res.ok:
            n_ok += 1
            assert res.refined and res.position_error < 1e-3
            assert np.linalg.norm(K.tool_position(db.robot, res.q)[0] - target) < 1e-3
            assert checker.is_free(res.q, obstacles, opts.safety_distance)
    assert n_ok >= 3
    with pytest.raises(InvalidInput, match="require_refined"):
        O.OMRMOptions(refine=False, require_refined=True)


def test_transition_may_leave_a_close_start_but_not_approach(db, checker, q_start):
    """A person 1 cm from the arm (inside d_s): moving away is allowed, the answer keeps clear."""
    S = K.capsule_segments(db.robot, q_start)[0]
    axis = S[5, 1] - S[5, 0]
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    base = S[5, 0] + 0.3 * axis
    arms = [
        make_obstacle(
            "arm", "sphere", base + sign * side * (db.robot.capsule_radius[5] + 0.05 + 0.01), radius=0.05
        )
        for sign in (1.0, -1.0)
    ]  # a fist next to the forearm, on whichever side nothing else is
    arm = max(arms, key=lambda a: checker.distance(q_start, [a]))
    d0 = checker.distance(q_start, [arm])
    assert 0.005 < d0 < 0.02
    res = O.reconfigure(db, q_start, X0 + np.array([0.0, 0.0, -0.02]), [arm], None, checker)
    assert res.ok, res.reason
    assert checker.is_free(res.q, [arm], 0.02)
    for t in C.motion_samples(db.robot, q_start, res.q, 0.002):
        assert checker.distance(q_start + t * (res.q - q_start), [arm]) >= d0 - 0.001 - 0.005


@pytest.mark.parametrize("seed", range(4))
def test_lazy_ranking_is_the_stable_ranking(seed):
    from planner.omrm.ranking import LazyRanking, _top

    rng = np.random.default_rng(seed)
    C_ = int(rng.integers(1, 4000))
    key = rng.integers(0, int(rng.integers(1, 300)), C_).astype(float) * rng.uniform(0.01, 3.0)  # ties
    key[rng.integers(0, C_, C_ // 10)] = np.inf
    expected = [i for i in np.argsort(key, kind="stable") if np.isfinite(key[i])]
    lazy = LazyRanking(key)
    order: list[int] = []
    while (b := lazy.take(int(rng.integers(1, 200)))).size:
        order.extend(b.tolist())
    assert order == expected
    cand = rng.uniform(-np.pi, np.pi, (C_, 5))
    q = rng.uniform(-4.0, 4.0, 6)
    lo, hi = np.full(6, -2 * np.pi), np.full(6, 2 * np.pi)
    rmse = _rmse_kernel(cand, q, lo, hi)
    top = _top(rmse, 16)
    assert top.tolist() == list(np.argsort(rmse, kind="stable")[:16])


@pytest.mark.parametrize("seed", range(3))
def test_screener_hands_out_exactly_the_candidates_layer_a_does_not_prove_colliding(db, q_start, seed):
    from planner.omrm.screening import Screener

    for target, obstacles in _scenes(db, q_start, 2, 400 + seed):
        ob = C.ObstacleSet.from_obstacles(obstacles)
        cq = np.ascontiguousarray(db.query(target).q)
        rmse = _rmse_kernel(cq, q_start, db.robot.lower, db.robot.upper)
        order = [i for i in np.argsort(rmse, kind="stable") if np.isfinite(rmse[i])]
        Q = _adjust_rows(cq, np.array(order), q_start, db.robot.lower, db.robot.upper)
        status, undecided = C.classify_segments(db.robot, C.segments(db.robot, Q), ob, 0.02, pairs=True)
        expected = [(r, int(order[r]), int(status[r])) for r in range(len(order)) if status[r] != C.COLLIDING]
        cands = db.query(target)
        s = Screener(db.robot, cands.index, cands.joints, q_start, ob, 0.02, 4, None)
        got = []
        while (i := s.next()) >= 0:
            got.append((s.rank, i, s.status))
            np.testing.assert_array_equal(s.q, Q[s.rank])
            np.testing.assert_array_equal(s.undecided[0], undecided[s.rank])
        assert got == expected and s.screened == len(order)


def test_last_resort_is_an_unrefined_free_answer_and_flagged(db, checker, q_start):
    """With no refinement step allowed, only candidates already within 1 mm count as refined;
    when none of the first ones is, the answer is the first free candidate with a free
    transition, unrefined and flagged, and require_refined refuses it."""
    opts = O.OMRMOptions(refine_iters=0)
    last_resorts = 0
    for target, obstacles in _scenes(db, q_start, 6, 500):
        res = O.reconfigure(db, q_start, target, obstacles, opts, checker)
        plain = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(refine=False), checker)
        strict = O.reconfigure(
            db, q_start, target, obstacles, dataclasses.replace(opts, require_refined=True), checker
        )
        assert res.ok == plain.ok
        if strict.ok:
            assert strict.refined and strict.position_error < 1e-3
        if not res.ok:
            continue
        assert checker.is_free(res.q, obstacles, 0.02)
        assert res.refined == (res.position_error < 1e-3)
        if not res.refined:
            last_resorts += 1
            assert res.q is not None and plain.q is not None
            np.testing.assert_array_equal(res.q, plain.q)  # the first free candidate, transition free
            assert strict.q is None or not np.array_equal(strict.q, plain.q)
    assert last_resorts >= 2


def test_budgets_end_the_search_with_a_reason(db, checker, q_start):
    target, obstacles = _scenes(db, q_start, 1, 11)[0]
    full = O.reconfigure(db, q_start, target, obstacles, None, checker)
    assert full.ok and full.transition_samples > 1
    res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(transition_budget=1), checker)
    assert not res.ok and "transition budget" in str(res.reason) and res.transition_samples >= 1
    res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(max_transitions=0), checker)
    assert not res.ok and "max_transitions" in str(res.reason)
    assert full.rank is not None and full.q is not None
    res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(screen_budget=full.rank + 1), checker)
    assert res.ok and res.q is not None and np.array_equal(res.q, full.q)
    if full.rank > 0:
        res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions(screen_budget=full.rank), checker)
        assert not res.ok and res.checked == full.rank
    for bad in ({"transition_budget": 0}, {"screen_budget": 0}, {"refine_lookahead": -1}):
        with pytest.raises(InvalidInput):
            O.OMRMOptions(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("reverse", [False, True])
def test_warm_up_loads_every_kernel_a_query_can_reach(reverse):
    """In a fresh process (no kernel loaded yet), warm_up leaves none of O.KERNELS unloaded,
    so no first query of a scene pays numba's cache load; and each listed name is a kernel.
    In reverse order too (the second compiling process of a first start, server.precompile)."""
    import ast
    import subprocess
    import sys

    code = (
        "import importlib\n"
        "from planner import omrm as O\n"
        "from planner.database import build_database\n"
        "db = build_database('ur5e', step_deg=12.0, cell=0.02)\n"
        "before = [m + '.' + k for m, k in O.KERNELS if getattr(importlib.import_module(m), k).signatures]\n"
        f"O.warm_up(db, reverse={reverse})\n"
        "after = [m + '.' + k for m, k in O.KERNELS if not getattr(importlib.import_module(m), k).signatures]\n"
        "print(repr((before, after)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    before, after = ast.literal_eval(out.stdout.strip().splitlines()[-1])
    assert after == [], f"not loaded by warm_up: {after}"
    assert len(before) < len(O.KERNELS)  # the database build loads some, not all


def test_failure_kind_and_its_exception(db, checker, q_start):
    """``failure`` names why a search found no answer; raise_for_failure maps it to the planner's errors."""
    from planner.errors import NoCollisionFreeCandidate, UnreachableTarget

    far = [3.0, 0.0, 0.2]
    for fn in (O.reconfigure, O.reconfigure_literal):
        res = fn(db, q_start, far, [], None, checker)
        assert not res.ok and res.failure == "unreachable" and res.target.tolist() == far
        with pytest.raises(UnreachableTarget) as info:
            res.raise_for_failure()
        assert str(info.value) == f"position {far} m: {res.reason}"

    target = X0 + np.array([0.0, -0.25, 0.0])
    blob = make_obstacle("blob", "sphere", target, radius=0.12)
    for fn in (O.reconfigure, O.reconfigure_literal):
        res = fn(db, q_start, target, [blob], None, checker)
        assert not res.ok and res.failure == "none_free" and res.candidates > 0
        with pytest.raises(NoCollisionFreeCandidate) as info:
            res.raise_for_failure()
        assert str(info.value) == f"{res.reason} ({res.checked} of {res.candidates} candidates examined)"
    res = O.reconfigure(db, q_start, target, [blob], O.OMRMOptions(screen_budget=1), checker)
    assert not res.ok and res.failure == "budget" and "screen_budget" in str(res.reason)
    with pytest.raises(NoCollisionFreeCandidate):
        res.raise_for_failure()

    target, obstacles = _scenes(db, q_start, 1, 11)[0]
    res = O.reconfigure(db, q_start, target, obstacles, None, checker)
    assert res.ok and res.failure is None and np.array_equal(res.target, target)
    assert res.raise_for_failure() is None
    for opts in (O.OMRMOptions(max_transitions=0), O.OMRMOptions(transition_budget=1)):
        res = O.reconfigure(db, q_start, target, obstacles, opts, checker)
        assert not res.ok and res.failure == "budget"
    touching = make_obstacle(
        "s", "sphere", K.capsule_segments(db.robot, q_start)[0, 5].mean(axis=0), radius=0.05
    )
    res = O.reconfigure(db, q_start, X0 + np.array([0.0, 0.03, 0.0]), [touching], None, checker)
    assert not res.ok and res.failure == "none_free"  # no transition from the start is free


def test_free_candidates_are_the_free_ones_in_ranking_order(db, checker, q_start):
    """free_candidates is the brute-force list: every FCL-free candidate, by (RMSE, index)."""
    for target, obstacles in _scenes(db, q_start, 2, 600):
        cq = np.ascontiguousarray(db.query(target).q)
        rmse = _rmse_kernel(cq, q_start, db.robot.lower, db.robot.upper)
        order = [i for i in np.argsort(rmse, kind="stable") if np.isfinite(rmse[i])]
        Q = _adjust_rows(cq, np.array(order), q_start, db.robot.lower, db.robot.upper)
        expected = [q for q in Q if checker.is_free(q, obstacles, 0.02)]
        found = O.free_candidates(db, q_start, target, obstacles, checker=checker)
        assert found.candidates == len(cq) and found.reason is None
        np.testing.assert_array_equal(found.q, np.array(expected).reshape(-1, 6))
        first = O.free_candidates(db, q_start, target, obstacles, limit=3, checker=checker)
        np.testing.assert_array_equal(first.q, found.q[:3])
    far = O.free_candidates(db, q_start, [3.0, 0.0, 0.2], [])
    assert (
        far.candidates == 0 and len(far) == 0 and far.q.shape == (0, 6) and "out of reach" in str(far.reason)
    )
    with pytest.raises(InvalidInput, match="limit"):
        O.free_candidates(db, q_start, X0, [], limit=0)


def _person_scene(db, q_start, seed):
    """A target near X0 and a standing person (a vertical cylinder, r 0.12-0.22 m) near the
    target's natural configuration family, the start kept 3 cm clear. Seeded."""
    checker = C.FclChecker(db.robot)
    rng = np.random.default_rng(seed)
    target = X0 + rng.uniform(-0.2, 0.2, 3)
    naive, _ = O.refine_configuration(db.robot, q_start, target, iters=20)
    S = K.capsule_segments(db.robot, naive)[0]
    for _ in range(30):
        k = rng.integers(1, 8)
        p = S[k, 0] + rng.uniform() * (S[k, 1] - S[k, 0])
        r = rng.uniform(0.12, 0.22)
        xy = p[:2] + rng.normal(size=2) * 0.1
        person = make_obstacle("person", "cylinder", [xy[0], xy[1], 0.9], [1, 0, 0, 0], radius=r, length=1.8)
        if checker.is_free(q_start, [person], 0.03):
            return target, [person]
    raise AssertionError(f"seed {seed}: no person position keeps the start free")


def test_complete_search_answers_where_the_latency_bounds_gave_up(db, checker, q_start):
    """The first 16 free candidates' transitions collide, a later one's does not: the default
    options stop at max_transitions ("budget"), the complete search answers, and its answer is
    free by an independent FCL check at the end and along the motion."""
    target, obstacles = _person_scene(db, q_start, 253)
    old = O.reconfigure(db, q_start, target, obstacles, None, checker)
    assert not old.ok and old.failure == "budget" and "max_transitions" in str(old.reason)
    assert old.transitions_checked == 16 and old.transitions_free == 0
    assert old.free_at_end >= old.transitions_checked
    res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions().complete(), checker)
    assert res.ok and res.failure is None and res.q is not None and res.rank is not None
    assert res.transitions_free == 1 and res.transitions_checked == res.transitions_skipped + 1 > 16
    assert checker.is_free(res.q, obstacles, 0.02)
    _assert_transition_free(checker, db.robot, q_start, res, obstacles)
    for stops in (O.OMRMOptions().complete(1e-6), O.OMRMOptions(hard_budget_ms=1e-6)):
        cut = O.reconfigure(db, q_start, target, obstacles, stops, checker)
        assert not cut.ok and cut.failure == "budget" and "hard budget" in str(cut.reason)
    with pytest.raises(InvalidInput, match="hard_budget_ms"):
        O.OMRMOptions(hard_budget_ms=0.0)


def test_complete_search_says_none_free_only_with_every_candidate_shown_colliding(db, checker, q_start):
    """none_free from the complete search: every candidate free at its end has a colliding
    transition (or none is free at all), and the exception carries the counters."""
    from planner.errors import NoCollisionFreeCandidate

    target, obstacles = _person_scene(db, q_start, 43)
    res = O.reconfigure(db, q_start, target, obstacles, O.OMRMOptions().complete(), checker)
    assert not res.ok and res.failure == "none_free" and res.checked == res.candidates
    assert res.free_at_end == res.transitions_checked == res.transitions_skipped > 16
    assert res.transitions_free == 0 and not res.fallback_tried
    with pytest.raises(NoCollisionFreeCandidate) as info:
        res.raise_for_failure()
    assert info.value.counts == res.counts() and info.value.counts["failure"] == "none_free"

    target = X0 + np.array([0.0, -0.25, 0.0])
    blob = make_obstacle("blob", "sphere", target, radius=0.12)
    res = O.reconfigure(db, q_start, target, [blob], O.OMRMOptions().complete(), checker)
    assert not res.ok and res.failure == "none_free"
    assert res.counts() == {
        "failure": "none_free", "candidates": res.candidates, "checked": res.candidates, "free_at_end": 0,
        "transitions_checked": 0, "transitions_free": 0, "fallback_tried": False,
    }  # fmt: skip


def _det(robot, q) -> float:
    return abs(float(np.linalg.det(K.flange_jacobian(robot, q)[0])))


@pytest.mark.parametrize("seed", range(3))
def test_no_answer_is_below_the_singularity_threshold(db, checker, q_start, seed):
    """Over seeded scenes and targets, default, unrefined and complete (minimising) searches:
    |det J| of the flange Jacobian (numpy, planner.kinematics) is never below the threshold."""
    robot = db.robot
    rng = np.random.default_rng(100 + seed)
    variants = [O.OMRMOptions(), O.OMRMOptions(refine=False), O.OMRMOptions().complete(5000.0)]
    answers = 0
    for target, obstacles in _scenes(db, q_start, 6, 200 + seed):
        q0 = q_start.copy()
        q0[5] = rng.uniform(-1.0, 1.0)
        for opts in variants:
            res = O.reconfigure(db, q0, target, obstacles, opts, checker)
            if res.ok:
                answers += 1
                assert _det(robot, res.q) >= robot.singularity_det_min, (opts, res)
    assert answers > 0


def test_a_refinement_ending_singular_is_not_accepted(db, checker, q_start, monkeypatch):
    """A refinement that ends precise and clear but with theta5 = 0 (the wrist singularity,
    det J = 0) is refused: the answer is the unrefined candidate, the refusals are counted."""
    from planner.omrm import search as S

    robot = db.robot
    real = S.refine_clear

    def singular(robot_, q, target, ob, d_s, **kw):
        q_ref, _, _, steps, _ = real(robot_, q, target, ob, d_s, **kw)
        q_ref = q_ref.copy()
        q_ref[4] = 0.0
        return q_ref, 0.0, True, steps, 1.0

    monkeypatch.setattr(S, "refine_clear", singular)
    res = O.reconfigure(db, q_start, X0 + np.array([0.05, 0.03, 0.0]), [], O.OMRMOptions(), checker)
    assert res.ok and not res.refined
    assert res.singular_rejected >= 1
    assert _det(robot, res.q) >= robot.singularity_det_min
    none = O.reconfigure(
        db, q_start, X0 + np.array([0.05, 0.03, 0.0]), [], O.OMRMOptions(require_refined=True), checker
    )
    assert not none.ok and "singularity threshold" in (none.reason or "")


@pytest.mark.parametrize("seed", range(2))
def test_minimized_answers_are_closer_and_pass_every_check(db, checker, q_start, seed):
    """minimize_joint_change: never a higher RMSE than the search's own answer; a moved answer
    is on its target, within limits, regular, free (FCL) and its straight motion is free."""
    robot = db.robot
    plain, mini = O.OMRMOptions(), O.OMRMOptions(minimize_joint_change=True)
    moved = 0
    for target, obstacles in _scenes(db, q_start, 6, 300 + seed):
        a = O.reconfigure(db, q_start, target, obstacles, plain, checker)
        b = O.reconfigure(db, q_start, target, obstacles, mini, checker)
        assert a.ok == b.ok
        if not a.ok:
            continue
        assert b.joint_change_rmse <= a.joint_change_rmse + 1e-12
        if b.minimized:
            moved += 1
            assert b.joint_change_rmse < a.joint_change_rmse and b.via is None
            assert np.linalg.norm(K.tool_position(robot, b.q)[0] - target) < 1e-3
            assert np.all(b.q >= robot.lower) and np.all(b.q <= robot.upper)
            assert _det(robot, b.q) >= robot.singularity_det_min
            assert checker.is_free(b.q, obstacles, plain.safety_distance)
            _assert_transition_free(checker, robot, q_start, b, obstacles)
    assert moved > 0


def test_without_refinement_the_answer_stays_a_database_candidate(db, checker, q_start):
    """minimize_joint_change leaves the database's grid as the refinement does: refine=False turns both off."""
    options = dataclasses.replace(O.OMRMOptions().complete(), refine=False)
    assert options.minimize_joint_change
    for target, obstacles in _scenes(db, q_start, 4, 400):
        res = O.reconfigure(db, q_start, target, obstacles, options, checker)
        if res.ok:
            assert not res.minimized and not res.refined
