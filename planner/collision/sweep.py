"""The fast conservative check of straight joint-space motions q0 -> q1, in bisection order.

A motion gets n + 1 evenly spaced samples t_i = i / n with n = ceil(L / max_step), where
L = sum_j |q1_j - q0_j| lever_j bounds how far any capsule-axis point travels along the whole
motion (a point's speed is at most sum_j |dq_j| |p - o_j|, and ``lever_j`` bounds |p - o_j| for
every capsule point joint j moves). Between neighbouring samples no capsule-axis point moves
more than ``max_step``: the same guarantee as :func:`planner.collision.motion_free` (the
continuous motion keeps a clearance of at least d_s - max_step / 2 when every sample is FREE).

Samples are visited in breadth-first bisection order (the middle first, then the quarters:
a van der Corput order, so a collision is usually found after a few samples), each with the
compiled verdict of :mod:`planner.collision.fast`. A FREE sample's margin c (each
clearance divided by how fast it can shrink along this motion, see :func:`_rates`: a
wrist pair only moves with the wrist joints, the base capsule never) proves the floor(c n)
samples on each side free too, so those are skipped. The first sample that is not FREE
ends the check: COLLIDING is final, AMBIGUOUS means only FCL can tell
(:func:`fast_motion_free` then asks the exact walk).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numba import njit

from planner.kinematics.capsules import _fast_configurations, robot_arrays
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .bounds import COLLIDING, FREE, HIT_MARGIN_M, TOL_M
from .fast import _config_verdict, _robot_args
from .fcl_checker import FclChecker
from .motion import _check_step, check_motion
from .obstacle_set import ObstacleSet, check_safety

SKIP_WANT = 8  # samples a pair's margin should skip before its cheap bound is accepted


@njit(cache=True, inline="always")
def _motion_samples_count(lever, q0, q1, max_step):  # type: ignore[no-untyped-def]
    """n >= 1: the motion q0 -> q1 (n,) [rad] gets the samples i / n, i = 0..n."""
    L = 0.0
    for j in range(q0.shape[0]):
        L += abs(q1[j] - q0[j]) * lever[j]
    return max(1, int(np.ceil(L / max_step)))


@njit(cache=True)
def _rates(lever, q0, q1, cap_frame, self_pairs, pad, want):  # type: ignore[no-untyped-def]
    """mv of :func:`planner.collision.fast._verdict` for q0 -> q1: margins in units of t.

    Along the motion, capsule k's points move at most R_k = sum_{j < f_k} |dq_j| lever_j per
    unit of t (only the joints before its frame f_k move it), and the distance of a self pair
    (u, w) changes at most at sum_{f_u <= j < f_w} |dq_j| lever_j (the joints between their
    frames; the rest move both rigidly together). Returns (pad, 1 / R_k (K,), 1 / R_uw (P,),
    want), a large number where a rate is 0.
    """
    n = q0.shape[0]
    cum = np.zeros(n + 1)
    for j in range(n):
        cum[j + 1] = cum[j] + abs(q1[j] - q0[j]) * lever[j]
    K = cap_frame.shape[0]
    inv_cap = np.empty(K)
    for k in range(K):
        r = cum[cap_frame[k]]
        inv_cap[k] = 1.0 / r if r > 0.0 else 1e300
    P = self_pairs.shape[0]
    inv_self = np.empty(P)
    for p in range(P):
        fu, fw = cap_frame[self_pairs[p, 0]], cap_frame[self_pairs[p, 1]]
        r = abs(cum[max(fu, fw)] - cum[min(fu, fw)])
        inv_self[p] = 1.0 / r if r > 0.0 else 1e300
    return pad, inv_cap, inv_self, want


@njit(cache=True)
def _sample_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                    self_pairs, ob, safety, tol, hit_margin, mv, q0, q1, i, n, q, S):  # type: ignore[no-untyped-def]  # fmt: skip
    t = i / n
    for j in range(q0.shape[0]):
        q[j] = q0[j] + t * (q1[j] - q0[j])
    return _config_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                           plane_z, self_pairs, ob, safety, tol, hit_margin, mv, q, S)  # fmt: skip


@njit(cache=True)
def _motion_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                    self_pairs, ob, safety, tol, hit_margin, pad, lever, q0, q1, max_step, check_start, check_end,
                    q, S, queue):  # type: ignore[no-untyped-def]  # fmt: skip
    """(verdict, t of the first non-FREE sample or 1.0, samples evaluated, n) of q0 -> q1 (n_j,) [rad].

    ``pad``: 1 to ask every clearance at a sample for the most it can shrink in half a sample
    spacing (see :func:`planner.collision.fast._verdict`), so that every point of a FREE
    motion, not only its samples, keeps ``safety``; 0 for the samples only.
    Scratch: q (n_j,), S (K, 9), queue (C, 2) int64 (a larger one is allocated when
    C < n / 2 + 2). ``check_start`` / ``check_end``: whether the end samples still need a
    verdict (a tree node already known FREE does not).
    """
    n = _motion_samples_count(lever, q0, q1, max_step)
    mv = _rates(lever, q0, q1, cap_frame, self_pairs, 0.5 * pad / n, SKIP_WANT / n)
    lo, hi, used = 0, n, 0
    if check_end:
        v, c = _sample_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                               plane_z, self_pairs, ob, safety, tol, hit_margin, mv, q0, q1, n, n, q, S)  # fmt: skip
        used += 1
        if v != FREE:
            return v, 1.0, used, n
        hi = n - int(c * n) - 1
    else:
        hi = n - 1
    if check_start:
        v, c = _sample_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                               plane_z, self_pairs, ob, safety, tol, hit_margin, mv, q0, q1, 0, n, q, S)  # fmt: skip
        used += 1
        if v != FREE:
            return v, 0.0, used, n
        lo = int(c * n) + 1
    else:
        lo = 1
    if lo > hi:
        return FREE, 1.0, used, n
    cap = queue.shape[0]
    if cap < n // 2 + 2:
        queue = np.empty((n // 2 + 2, 2), dtype=np.int64)
        cap = queue.shape[0]
    head, size = 0, 1
    queue[0, 0], queue[0, 1] = lo, hi
    while size > 0:
        a, b = queue[head, 0], queue[head, 1]
        head = (head + 1) % cap
        size -= 1
        mid = (a + b) // 2
        v, c = _sample_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                               plane_z, self_pairs, ob, safety, tol, hit_margin, mv, q0, q1, mid, n, q, S)  # fmt: skip
        used += 1
        if v != FREE:
            return v, mid / n, used, n
        s = int(c * n)
        if a <= mid - s - 1:
            tail = (head + size) % cap
            queue[tail, 0], queue[tail, 1] = a, mid - s - 1
            size += 1
        if mid + s + 1 <= b:
            tail = (head + size) % cap
            queue[tail, 0], queue[tail, 1] = mid + s + 1, b
            size += 1
    return FREE, 1.0, used, n


@njit(cache=True)
def _motions_batch(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                   self_pairs, ob, safety, tol, hit_margin, lever, Q0, Q1, max_step, status, used, samples):  # type: ignore[no-untyped-def]  # fmt: skip
    """For each motion Q0[i] -> Q1[i] (N, n_j) [rad]: status (N,) int8, used (N,), samples (N,) = n + 1."""
    q = np.empty(Q0.shape[1])
    S = np.empty((cap_frame.shape[0], 9))
    queue = np.empty((256, 2), dtype=np.int64)
    for i in range(Q0.shape[0]):
        v, _, u, n = _motion_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius,
                                     plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, 0.0, lever,
                                     Q0[i], Q1[i], max_step, True, True, q, S, queue)  # fmt: skip
        status[i] = v
        used[i] = u
        samples[i] = n + 1


def fast_motions(
    robot: RobotModel,
    q0: object,
    q1: object,
    obstacle_set: ObstacleSet | Iterable[Obstacle],
    safety: float,
    max_step_m: float = 0.01,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compiled verdicts of the motions q0[i] -> q1[i] ((N, 6) each, [rad]), both ends included.

    Returns:
        (status (N,) int8 FREE / COLLIDING / AMBIGUOUS, samples evaluated (N,), samples of the
        motion's schedule (N,) = n + 1).
    """
    Q0 = _fast_configurations(q0, robot.n_joints)
    Q1 = _fast_configurations(q1, robot.n_joints)
    if Q0.shape != Q1.shape:
        Q0, Q1 = np.broadcast_arrays(Q0, Q1)
        Q0, Q1 = np.ascontiguousarray(Q0), np.ascontiguousarray(Q1)
    ob = ObstacleSet.from_obstacles(obstacle_set)
    N = Q0.shape[0]
    status = np.empty(N, dtype=np.int8)
    used = np.empty(N, dtype=np.int64)
    samples = np.empty(N, dtype=np.int64)
    _motions_batch(*_robot_args(robot), ob.packed, check_safety(safety), TOL_M, HIT_MARGIN_M,
                   robot_arrays(robot).lever, Q0, Q1, _check_step(max_step_m), status, used, samples)  # type: ignore[call-arg]  # fmt: skip
    return status, used, samples


def fast_motion_free(
    robot: RobotModel,
    q0: object,
    q1: object,
    obstacle_set: ObstacleSet | Iterable[Obstacle],
    safety: float,
    max_step_m: float = 0.01,
    checker: FclChecker | None = None,
) -> bool:
    """True when the straight motion q0 -> q1 (6,) [rad] is free with ``safety`` [m].

    The compiled bisection check; a motion it leaves AMBIGUOUS is decided by the exact walk
    (:func:`planner.collision.check_motion`, layer (a) with FCL). Both checks give the same
    guarantee at ``max_step_m`` (every sample free, no capsule point moving more than
    ``max_step_m`` between samples) on different sample schedules, so near the safety distance
    one may accept a motion the other rejects; inflate ``safety`` by ``max_step_m / 2`` to
    make every point of an accepted motion free with the original safety distance.
    """
    ob = ObstacleSet.from_obstacles(obstacle_set)
    status, _, _ = fast_motions(robot, q0, q1, ob, safety, max_step_m)
    if status[0] == FREE:
        return True
    if status[0] == COLLIDING:
        return False
    Q0 = _fast_configurations(q0, robot.n_joints)[0]
    Q1 = _fast_configurations(q1, robot.n_joints)[0]
    return check_motion(robot, Q0, Q1, ob, check_safety(safety), _check_step(max_step_m), checker).free
