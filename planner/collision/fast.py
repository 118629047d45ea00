"""The fast conservative check of configurations: compiled, batched, early exit, never a false FREE.

One compiled pass per configuration: the chain (sin/cos once per joint), the capsule axis
segments into a small structure-of-arrays scratch ``S`` (K, 9) = (a, b, midpoint) [m], then

1. the mounting plane (exact, as :func:`planner.collision.classify`), checked as each capsule
   is placed: a capsule below it ends the pass before the rest of the chain is computed,
2. every capsule-obstacle pair: a bounding-sphere bound (|mid_k - c_m| - h_k - bound_m, with
   h_k the half length of capsule k), for boxes the slab bound
   sqrt(sum_i g_i^2) (g_i = the smallest excess of |l_i| over the half extent along the
   segment, local coordinates l = R^T (p - c); the distance to a box is at least the distance
   to its slabs, and a sum's minimum is at least the sum of the minima), for capsules the
   midpoint's distance to the obstacle's axis (less h_k), then for spheres and capsules the
   exact closed form; a pair these cannot prove free goes to layer (a)'s
   ``_pair_bounds`` with its cutoffs and margins (a motion check asks for more than a proof:
   the next bound is tried while the pair's margin would skip few samples),
3. the self pairs: a bounding-sphere bound, the shorter capsule's midpoint against the other
   axis (less the half length), then the exact segment distance.

The first proven collision ends the pass. Every bound is a lower bound on the true
distance, and a pair the cheap bounds cannot settle gets layer (a)'s own verdict, so the
verdict is the one :func:`planner.collision.classify` gives (FREE, COLLIDING or AMBIGUOUS),
only cheaper; tests/test_fast_collision.py checks the equality and the agreement with FCL.

The pass also returns the configuration's margin: the smallest of the obstacle clearances
above ``d_s + TOL_M`` (radius included), of the plane clearances and of the self clearances,
each divided by how fast it can shrink. In metres (unit rates for capsules, 2 for self
pairs, whose capsules both move): while no capsule-axis point moves more than the margin, the
configuration stays FREE. :mod:`planner.collision.sweep` passes each capsule's and each self
pair's own travel rate along a motion and skips the samples the margin proves free.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable

import numpy as np
from numba import njit, prange

from planner.geometry import point_segment, segment_segment
from planner.kinematics.capsules import _fast_configurations, robot_arrays
from planner.kinematics.fastfk import _place_soa
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .bounds import AMBIGUOUS, COLLIDING, FREE, HIT_MARGIN_M, TOL_M, _hit_margin, _pair_bounds
from .fcl_checker import FclChecker, free_config
from .obstacle_set import ObstacleSet, check_safety

PARALLEL_MIN = 4096  # batches at least this large run on every thread (prange over blocks)
_BLOCK = 512  # configurations per prange block
_BIG = 1e300


@njit(cache=True, inline="always")
def _box_slab_lb(S, k, m, center, rot, half):  # type: ignore[no-untyped-def]
    """Lower bound [m] on the distance of segment k of S to box m (the slab bound)."""
    total = 0.0
    for i in range(3):
        pa = (
            rot[m, 0, i] * (S[k, 0] - center[m, 0])
            + rot[m, 1, i] * (S[k, 1] - center[m, 1])
            + rot[m, 2, i] * (S[k, 2] - center[m, 2])
        )
        pb = (
            rot[m, 0, i] * (S[k, 3] - center[m, 0])
            + rot[m, 1, i] * (S[k, 4] - center[m, 1])
            + rot[m, 2, i] * (S[k, 5] - center[m, 2])
        )
        h = half[m, i]
        g = 0.0
        if pa > h and pb > h:
            g = min(pa, pb) - h
        elif pa < -h and pb < -h:
            g = -max(pa, pb) - h
        total += g * g
    return math.sqrt(total)


@njit(cache=True, inline="always")
def _obstacle_pair(S, k, m, hk, rk, ob, safety, tol, hit_margin, want):  # type: ignore[no-untyped-def]
    """(verdict of the pair, margin [m]) for capsule k of S against obstacle m.

    FREE with margin = lower bound - (d_s + tol + r_k) >= 0; COLLIDING (layer (a) proves
    it); AMBIGUOUS (only FCL can tell), margin 0 for both. A cheaper bound that proves the
    pair free is accepted once its margin reaches ``want`` [m]; below that the next, tighter
    bound is tried (a larger margin lets a motion check skip more samples).
    """
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    free_at = safety + tol + rk
    enough = free_at + want
    dx = S[k, 6] - center[m, 0]
    dy = S[k, 7] - center[m, 1]
    dz = S[k, 8] - center[m, 2]
    lb = math.sqrt(dx * dx + dy * dy + dz * dz) - hk - bound[m]
    if lb >= enough:
        return FREE, lb - free_at
    km = kind[m]
    if km == 1:  # sphere: exact
        lb = point_segment(center[m, 0], center[m, 1], center[m, 2], S[k, 0], S[k, 1], S[k, 2],
                           S[k, 3], S[k, 4], S[k, 5]) - radius[m]  # fmt: skip
    elif km == 3:  # capsule: the midpoint's distance to its axis first, then exact
        lb = point_segment(S[k, 6], S[k, 7], S[k, 8], seg_a[m, 0], seg_a[m, 1], seg_a[m, 2],
                           seg_b[m, 0], seg_b[m, 1], seg_b[m, 2]) - hk - radius[m]  # fmt: skip
        if lb >= enough:
            return FREE, lb - free_at
        lb = segment_segment(
            S[k, 0], S[k, 1], S[k, 2], S[k, 3], S[k, 4], S[k, 5],
            seg_a[m, 0], seg_a[m, 1], seg_a[m, 2], seg_b[m, 0], seg_b[m, 1], seg_b[m, 2],
        ) - radius[m]  # fmt: skip
    elif km == 0:
        lb = max(lb, _box_slab_lb(S, k, m, center, rot, half))
        if lb >= enough:
            return FREE, lb - free_at
    if (km == 1 or km == 3) and lb >= free_at:
        return FREE, lb - free_at
    hit_below = safety - _hit_margin(km, tol, hit_margin) + rk
    if km == 1 or km == 3:
        return (COLLIDING if lb < hit_below else AMBIGUOUS), 0.0
    lo, ub = _pair_bounds(
        S[k, 0], S[k, 1], S[k, 2], S[k, 3], S[k, 4], S[k, 5], m, kind, center, rot, half, radius, bound,
        seg_a, seg_b, free_at, hit_below,
    )  # fmt: skip
    lo = max(lo, lb)
    if ub < hit_below:
        return COLLIDING, 0.0
    if lo >= free_at:
        return FREE, lo - free_at
    return AMBIGUOUS, 0.0


@njit(cache=True, inline="always")
def _verdict(S, half_len, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, mv):  # type: ignore[no-untyped-def]
    """(verdict, margin) of the configuration whose capsule segments are S (K, 9) [m].

    mv = (pad, inv_cap (K,), inv_self (P,), want). Each clearance is divided by how fast it
    can shrink (``1 / inv_cap[k]`` for capsule k's obstacle and plane clearances,
    ``1 / inv_self[p]`` for self pair p) and the smallest quotient is the margin (meaningful
    for FREE only; with unit rates, 2 for self pairs, it is in metres: see the module
    docstring). A pair's cheap bound is refined while its quotient is below ``want``. Every
    clearance must also exceed ``pad`` times its rate: with pad = 0 the verdict is
    :func:`planner.collision.classify`'s; with pad > 0 a clearance short of it is COLLIDING,
    so that every point within pad (times the rate) of a FREE sample keeps the safety distance
    and is above the plane and clear of itself. The first proven collision returns at once.
    """
    K = S.shape[0]
    M = ob[0].shape[0]
    pad, inv_cap, inv_self, want = mv
    margin = _BIG
    for k in range(K):
        if plane_checked[k]:
            c = min(S[k, 2], S[k, 5]) - cap_radius[k] - plane_z - pad / inv_cap[k]
            if c < 0.0:
                return COLLIDING, 0.0
            margin = min(margin, c * inv_cap[k])
    status = FREE
    for k in range(K):
        hk, rk = half_len[k], cap_radius[k]
        for m in range(M):
            v, c = _obstacle_pair(
                S, k, m, hk, rk, ob, safety + pad / inv_cap[k], tol, hit_margin, want / inv_cap[k]
            )
            if v == COLLIDING:
                return COLLIDING, 0.0
            if v == AMBIGUOUS:
                status = AMBIGUOUS
            margin = min(margin, c * inv_cap[k])
    for p in range(self_pairs.shape[0]):
        u, w = self_pairs[p, 0], self_pairs[p, 1]
        touch = cap_radius[u] + cap_radius[w] + pad / inv_self[p]
        dx = S[u, 6] - S[w, 6]
        dy = S[u, 7] - S[w, 7]
        dz = S[u, 8] - S[w, 8]
        lb = math.sqrt(dx * dx + dy * dy + dz * dz) - half_len[u] - half_len[w]
        enough = touch + want / inv_self[p]
        if lb < enough:  # the shorter one's midpoint against the other's axis
            if half_len[u] > half_len[w]:
                u, w = w, u
            lb = point_segment(S[u, 6], S[u, 7], S[u, 8], S[w, 0], S[w, 1], S[w, 2], S[w, 3], S[w, 4],
                               S[w, 5]) - half_len[u]  # fmt: skip
        if lb < enough:
            lb = max(lb, segment_segment(
                S[u, 0], S[u, 1], S[u, 2], S[u, 3], S[u, 4], S[u, 5],
                S[w, 0], S[w, 1], S[w, 2], S[w, 3], S[w, 4], S[w, 5],
            ))  # fmt: skip
            if lb < touch:
                return COLLIDING, 0.0
        margin = min(margin, (lb - touch) * inv_self[p])
    return status, margin


@njit(cache=True)
def _metres(K, P, pad):  # type: ignore[no-untyped-def]
    """mv for :func:`_verdict` with margins and ``pad`` in metres: (pad, ones (K,), halves (P,), 0)."""
    return pad, np.ones(K), np.full(P, 0.5), 0.0


@njit(cache=True)
def _config_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                    self_pairs, ob, safety, tol, hit_margin, mv, q, S):  # type: ignore[no-untyped-def]  # fmt: skip
    """(verdict, margin) of configuration q (n,) [rad]; S (K, 9) scratch; ``mv`` as :func:`_verdict`."""
    if not _place_soa(
        origins, axes, cap_frame, cap_a, cap_b, q, S, plane_checked, cap_radius, plane_z, mv[0], mv[1]
    ):
        return COLLIDING, 0.0  # below the mounting plane: the rest of the chain is not placed
    return _verdict(
        S, half_len, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, mv
    )


@njit(cache=True)
def _batch_range(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                 self_pairs, ob, safety, tol, hit_margin, Q, out, start, stop):  # type: ignore[no-untyped-def]  # fmt: skip
    """out[i] = verdict of Q[i] (N, n) [rad] for start <= i < stop (out (N,) int8)."""
    S = np.empty((cap_frame.shape[0], 9))
    mv = _metres(cap_frame.shape[0], self_pairs.shape[0], 0.0)
    for i in range(start, stop):
        v, _ = _config_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                               plane_z, self_pairs, ob, safety, tol, hit_margin, mv, Q[i], S)  # fmt: skip
        out[i] = v


@njit(cache=True, parallel=True)
def _batch_parallel(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                    self_pairs, ob, safety, tol, hit_margin, Q, out):  # type: ignore[no-untyped-def]  # fmt: skip
    """:func:`_batch_range` over all of Q (N, n) [rad] in blocks of ``_BLOCK``, one prange task each."""
    N = Q.shape[0]
    blocks = (N + _BLOCK - 1) // _BLOCK
    for b in prange(blocks):
        _batch_range(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                     self_pairs, ob, safety, tol, hit_margin, Q, out, b * _BLOCK, min(N, (b + 1) * _BLOCK))  # fmt: skip


@njit(cache=True)
def _one_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked, plane_z,
                 self_pairs, ob, safety, tol, hit_margin, pad, q):  # type: ignore[no-untyped-def]  # fmt: skip
    """(verdict, margin [m]) of one configuration q (n,) [rad] (``pad`` as :func:`_verdict`)."""
    mv = _metres(cap_frame.shape[0], self_pairs.shape[0], pad)
    S = np.empty((cap_frame.shape[0], 9))
    return _config_verdict(origins, axes, cap_frame, cap_a, cap_b, half_len, cap_radius, plane_checked,
                           plane_z, self_pairs, ob, safety, tol, hit_margin, mv, q, S)  # fmt: skip


@functools.lru_cache(maxsize=8)
def _robot_args(robot: RobotModel) -> tuple:  # type: ignore[type-arg]
    """The robot's leading kernel arguments: origins, axes, cap_frame, cap_a, cap_b, half_len,
    cap_radius, plane_checked, plane_z, self_pairs (cached per model)."""
    ra = robot_arrays(robot)
    half_len = np.ascontiguousarray(0.5 * ra.cap_length)
    return (ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, half_len, ra.radius, ra.plane_checked,
            float(robot.mounting_plane_z), ra.self_pairs)  # fmt: skip


def fast_classify(
    robot: RobotModel,
    q: object,
    obstacle_set: ObstacleSet | Iterable[Obstacle],
    safety: float,
    *,
    parallel: bool = False,
) -> np.ndarray:
    """Verdicts (N,) int8 (FREE, COLLIDING, AMBIGUOUS) of configurations ``q`` (N, 6) [rad].

    The same verdicts as :func:`planner.collision.classify`, in one compiled pass per
    configuration (FK inlined, early exit). ``parallel``: run batches of at least
    ``PARALLEL_MIN`` on every numba thread (prange over blocks); off by default, because
    numba's default "workqueue" threading layer must not be entered from two Python threads
    at once (a service plans on several); the planner's own calls stay on the calling thread.

    Args:
        robot: the robot model.
        q: (N, 6) or (6,) [rad].
        obstacle_set: packed obstacles (an iterable of Obstacle is packed here).
        safety: d_s >= 0 [m].
    """
    Q = _fast_configurations(q, robot.n_joints)
    ob = ObstacleSet.from_obstacles(obstacle_set)
    d_s = check_safety(safety)
    out = np.empty(Q.shape[0], dtype=np.int8)
    args = _robot_args(robot)
    use_threads = bool(parallel) and Q.shape[0] >= PARALLEL_MIN
    if use_threads:
        _batch_parallel(*args, ob.packed, d_s, TOL_M, HIT_MARGIN_M, Q, out)  # type: ignore[call-arg]
    else:
        _batch_range(*args, ob.packed, d_s, TOL_M, HIT_MARGIN_M, Q, out, 0, Q.shape[0])  # type: ignore[call-arg]
    return out


def fast_free(
    robot: RobotModel,
    q: object,
    obstacle_set: ObstacleSet | Iterable[Obstacle],
    safety: float,
    checker: FclChecker | None = None,
    *,
    parallel: bool = False,
) -> np.ndarray:
    """Exact verdicts (N,) bool of configurations ``q`` (N, 6) [rad]: True when free with ``safety``.

    :func:`fast_classify` first; FCL (:func:`planner.collision.free_config`, on the pairs
    layer (a) leaves open) decides the AMBIGUOUS ones. The verdict of
    :meth:`FclChecker.is_free`, as :func:`free_config` gives it.
    """
    Q = _fast_configurations(q, robot.n_joints)
    ob = ObstacleSet.from_obstacles(obstacle_set)
    status = fast_classify(robot, Q, ob, safety, parallel=parallel)
    free = status == FREE
    open_ = np.flatnonzero(status == AMBIGUOUS)
    if open_.size:
        ch = checker if checker is not None else FclChecker(robot)
        for i in open_:
            free[i] = free_config(robot, Q[i], ob, safety, ch)
    return free
