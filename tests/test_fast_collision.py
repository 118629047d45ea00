"""The fast compiled checks: the same verdicts as layer (a), never a false FREE against FCL."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numba import njit

from planner import collision as C
from planner import kinematics as K
from planner.kinematics.fastfk import _place_soa, _sincos
from planner.obstacles import make_obstacle

SAFETY = 0.02


@njit(cache=False)
def _sincos_many(x):  # type: ignore[no-untyped-def]
    out = np.empty((x.shape[0], 2))
    for i in range(x.shape[0]):
        out[i, 0], out[i, 1] = _sincos(x[i])
    return out


@njit(cache=False)
def _place_many(origins, axes, cap_frame, cap_a, cap_b, Q):  # type: ignore[no-untyped-def]
    K = cap_frame.shape[0]
    out = np.empty((Q.shape[0], K, 9))
    no = np.zeros(K, dtype=np.bool_)
    for i in range(Q.shape[0]):
        _place_soa(
            origins, axes, cap_frame, cap_a, cap_b, Q[i], out[i], no, np.zeros(K), 0.0, 0.0, np.ones(K)
        )
    return out


def _person_and_box():
    return C.ObstacleSet.from_obstacles(
        [
            make_obstacle("person", "capsule", (0.35, -0.5, 0.75), radius=0.15, length=1.2),
            make_obstacle("box", "box", (0.45, 0.15, 0.1), size=(0.3, 0.2, 0.2)),
        ]
    )


def _all_kinds():
    s45 = math.sqrt(0.5)
    return C.ObstacleSet.from_obstacles(
        [
            make_obstacle("person", "capsule", (0.35, -0.5, 0.75), radius=0.15, length=1.2),
            make_obstacle(
                "box", "box", (0.45, 0.15, 0.1), size=(0.3, 0.2, 0.2), orientation=(s45, 0, 0, s45)
            ),
            make_obstacle("ball", "sphere", (-0.3, 0.4, 0.5), radius=0.12),
            make_obstacle("post", "cylinder", (-0.4, -0.3, 0.4), radius=0.06, length=0.8),
        ]
    )


def test_sincos_matches_libm():
    x = np.random.default_rng(0).uniform(-8 * np.pi, 8 * np.pi, 200_000)
    sc = _sincos_many(x)
    assert np.max(np.abs(sc[:, 0] - np.sin(x))) < 5e-15
    assert np.max(np.abs(sc[:, 1] - np.cos(x))) < 5e-15


def test_scalar_fk_matches_the_reference(ur5e, rng):
    Q = rng.uniform(ur5e.lower, ur5e.upper, (500, 6))
    ra = C.robot_arrays(ur5e)
    S = _place_many(ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, Q)
    ref = K.capsule_segments(ur5e, Q)  # (N, K, 2, 3)
    np.testing.assert_allclose(S[:, :, 0:3], ref[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(S[:, :, 3:6], ref[:, :, 1], atol=1e-12)
    np.testing.assert_allclose(S[:, :, 6:9], ref.mean(axis=2), atol=1e-12)


@pytest.mark.parametrize("scene", [_person_and_box, _all_kinds])
@pytest.mark.parametrize("safety", [0.0, SAFETY, 0.05])
def test_same_verdicts_as_layer_a(ur5e, rng, scene, safety):
    ob = scene()
    Q = rng.uniform(ur5e.lower, ur5e.upper, (20_000, 6))
    fast = C.fast_classify(ur5e, Q, ob, safety)
    np.testing.assert_array_equal(fast, C.classify(ur5e, Q, ob, safety))
    np.testing.assert_array_equal(C.fast_classify(ur5e, Q, ob, safety, parallel=True), fast)
    assert (fast == C.FREE).sum() > 1000 and (fast == C.COLLIDING).sum() > 1000


def _near_obstacles(ur5e, rng, n):
    """Configurations whose tool is near the person or the box (where verdicts are close calls)."""
    Q = rng.uniform(-np.pi, np.pi, (40 * n, 6))
    tool = K.tool_position(ur5e, Q)
    near = (np.linalg.norm(tool[:, :2] - [0.35, -0.5], axis=1) < 0.35) | (
        np.linalg.norm(tool - [0.45, 0.15, 0.1], axis=1) < 0.35
    )
    return Q[near][:n]


def test_never_free_where_fcl_collides(ur5e, rng):
    ob = _all_kinds()
    checker = C.FclChecker(ur5e)
    Q = np.vstack([_near_obstacles(ur5e, rng, 1500), rng.uniform(ur5e.lower, ur5e.upper, (1500, 6))])
    status = C.fast_classify(ur5e, Q, ob, SAFETY)
    exact = C.fast_free(ur5e, Q, ob, SAFETY, checker)
    truth = np.array([checker.is_free(q, ob, SAFETY) for q in Q])
    assert not np.any((status == C.FREE) & ~truth)  # never a false FREE
    np.testing.assert_array_equal(exact, truth)  # with FCL on the ambiguous: FCL's verdict
    assert np.mean(status != C.AMBIGUOUS) > 0.95  # the fast layer settles almost all


@given(arrays(np.float64, 6, elements=st.floats(-np.pi, np.pi)))
def test_free_verdict_is_free_for_fcl(q):
    from planner.robot import load_robot

    robot = load_robot("ur5e")
    ob = _person_and_box()
    if C.fast_classify(robot, q, ob, SAFETY)[0] == C.FREE:
        assert C.FclChecker(robot).is_free(q, ob, SAFETY)


def _motions(ur5e, rng, n, length):
    Q0 = _near_obstacles(ur5e, rng, n)
    d = rng.normal(size=Q0.shape)
    return Q0, Q0 + length * d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("length", [0.2, 1.0])
def test_free_motions_are_free_at_fine_resolution(ur5e, rng, length):
    """A motion the compiled check calls FREE keeps d_s - max_step / 2 everywhere (FCL at 2 mm)."""
    ob = _person_and_box()
    checker = C.FclChecker(ur5e)
    Q0, Q1 = _motions(ur5e, rng, 300, length)
    status, used, samples = C.fast_motions(ur5e, Q0, Q1, ob, SAFETY, 0.01)
    free = np.flatnonzero(status == C.FREE)
    assert len(free) > 20 and np.all(used <= samples)
    for i in free[:40]:
        for t in C.motion_samples(ur5e, Q0[i], Q1[i], 0.002):
            assert checker.is_free(Q0[i] + t * (Q1[i] - Q0[i]), ob, SAFETY - 0.005)


def test_motion_verdicts_agree_with_the_exact_walk(ur5e, rng):
    ob = _person_and_box()
    checker = C.FclChecker(ur5e)
    Q0, Q1 = _motions(ur5e, rng, 300, 0.6)
    status, _, _ = C.fast_motions(ur5e, Q0, Q1, ob, SAFETY, 0.01)
    walk = np.array(
        [C.motion_free(ur5e, a, b, ob, SAFETY, 0.01, checker)[0] for a, b in zip(Q0, Q1, strict=True)]
    )
    # a COLLIDING motion has a colliding configuration on it: the walk cannot call it free
    # unless that configuration lies between two of its samples (then within 5 mm of d_s)
    colliding = status == C.COLLIDING
    assert np.mean(walk[colliding]) < 0.05
    assert np.mean((status == C.FREE) == walk) > 0.9
    for i in np.flatnonzero(status == C.AMBIGUOUS)[:5]:
        assert C.fast_motion_free(ur5e, Q0[i], Q1[i], ob, SAFETY, 0.01, checker) == walk[i]
