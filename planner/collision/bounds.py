"""The compiled kernels of layer (a): distance bounds per capsule-obstacle pair and verdicts.

``_pair_bounds`` bounds the distance between a link segment and one obstacle
(``lb <= true distance <= ub``; closed forms for spheres and capsules, golden-section search
for boxes and cylinders); the other kernels turn those bounds, and the exact self and plane
checks, into per-configuration verdicts FREE, COLLIDING or AMBIGUOUS with the margins
``TOL_M`` and ``HIT_MARGIN_M`` (see :mod:`planner.collision`). The Python API over these
kernels is :mod:`planner.collision.conservative`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.geometry import (
    SHAPE_BOX,
    SHAPE_CYLINDER,
    point_segment,
    segment_convex_bounds,
    segment_segment,
)
from planner.kinematics.capsules import _place_segments

FREE, COLLIDING, AMBIGUOUS = 0, 1, 2
TOL_M = 1e-5  # [m] numerical slack of a FREE verdict
HIT_MARGIN_M = 0.002  # [m] a COLLIDING verdict needs an attained distance this far below d_s
GOLDEN_ITERS = 40  # bracket 0.618^40 ~ 4e-9 of the segment: slack far below TOL_M
_INF = math.inf


@njit(cache=True, inline="always")
def _pair_bounds(
    ax, ay, az, bx, by, bz, m, kind, center, rot, half, radius, bound, seg_a, seg_b, cutoff, hit
):  # type: ignore[no-untyped-def]
    """(lb, ub) [m] on the signed distance between segment ab and obstacle m.

    Box and cylinder searches stop early once lb >= cutoff or ub < hit.
    """
    cx, cy, cz = center[m, 0], center[m, 1], center[m, 2]
    dc = point_segment(cx, cy, cz, ax, ay, az, bx, by, bz)
    cheap = dc - bound[m]
    if cheap >= cutoff:
        return cheap, _INF
    km = kind[m]
    if km == 1:  # sphere
        d = dc - radius[m]
        return d, d
    if km == 3:  # capsule
        sa, sb = seg_a[m], seg_b[m]
        d = segment_segment(ax, ay, az, bx, by, bz, sa[0], sa[1], sa[2], sb[0], sb[1], sb[2]) - radius[m]
        return d, d
    # box or cylinder: local coordinates l = R^T (p - c)
    pax, pay, paz = ax - cx, ay - cy, az - cz
    pbx, pby, pbz = bx - cx, by - cy, bz - cz
    lax = rot[m, 0, 0] * pax + rot[m, 1, 0] * pay + rot[m, 2, 0] * paz
    lay = rot[m, 0, 1] * pax + rot[m, 1, 1] * pay + rot[m, 2, 1] * paz
    laz = rot[m, 0, 2] * pax + rot[m, 1, 2] * pay + rot[m, 2, 2] * paz
    lbx = rot[m, 0, 0] * pbx + rot[m, 1, 0] * pby + rot[m, 2, 0] * pbz
    lby = rot[m, 0, 1] * pbx + rot[m, 1, 1] * pby + rot[m, 2, 1] * pbz
    lbz = rot[m, 0, 2] * pbx + rot[m, 1, 2] * pby + rot[m, 2, 2] * pbz
    if km == 0:
        return segment_convex_bounds(
            SHAPE_BOX,
            lax,
            lay,
            laz,
            lbx,
            lby,
            lbz,
            half[m, 0],
            half[m, 1],
            half[m, 2],
            cutoff,
            hit,
            GOLDEN_ITERS,
        )
    return segment_convex_bounds(
        SHAPE_CYLINDER, lax, lay, laz, lbx, lby, lbz, radius[m], half[m, 2], 0.0, cutoff, hit, GOLDEN_ITERS
    )


@njit(cache=True)
def _min_clearance_kernel(segs, cap_radius, kind, center, rot, half, radius, bound, seg_a, seg_b, out):  # type: ignore[no-untyped-def]
    N, K = segs.shape[0], segs.shape[1]
    M = kind.shape[0]
    for i in range(N):
        best = _INF
        for k in range(K):
            rk = cap_radius[k]
            ax, ay, az = segs[i, k, 0, 0], segs[i, k, 0, 1], segs[i, k, 0, 2]
            bx, by, bz = segs[i, k, 1, 0], segs[i, k, 1, 1], segs[i, k, 1, 2]
            for m in range(M):
                lb, _ = _pair_bounds(
                    ax,
                    ay,
                    az,
                    bx,
                    by,
                    bz,
                    m,
                    kind,
                    center,
                    rot,
                    half,
                    radius,
                    bound,
                    seg_a,
                    seg_b,
                    best + rk,
                    -_INF,
                )
                if lb - rk < best:
                    best = lb - rk
        out[i] = best


@njit(cache=True, inline="always")
def _self_plane_collides(segs, i, cap_radius, plane_checked, plane_z, self_pairs):  # type: ignore[no-untyped-def]
    K = segs.shape[1]
    for k in range(K):
        if plane_checked[k]:
            zmin = min(segs[i, k, 0, 2], segs[i, k, 1, 2]) - cap_radius[k]
            if zmin < plane_z:
                return True
    for p in range(self_pairs.shape[0]):
        u, v = self_pairs[p, 0], self_pairs[p, 1]
        a, b, c, d = segs[i, u, 0], segs[i, u, 1], segs[i, v, 0], segs[i, v, 1]
        dist = segment_segment(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], d[0], d[1], d[2])
        if dist < cap_radius[u] + cap_radius[v]:
            return True
    return False


@njit(cache=True, inline="always")
def _hit_margin(kind, tol, hit_margin):  # type: ignore[no-untyped-def]
    """COLLIDING margin below d_s: FCL is exact for spheres and capsules, GJK for the rest."""
    return tol if kind == 1 or kind == 3 else hit_margin


@njit(cache=True, inline="always")
def _classify_one(
    segs, i, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided
):  # type: ignore[no-untyped-def]
    """Verdict of configuration i; marks the obstacle pairs layer (a) leaves open in undecided[i]."""
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    K = segs.shape[1]
    M = kind.shape[0]
    if _self_plane_collides(segs, i, cap_radius, plane_checked, plane_z, self_pairs):
        return COLLIDING
    status = FREE
    for k in range(K):
        rk = cap_radius[k]
        free_at = safety + tol + rk
        ax, ay, az = segs[i, k, 0, 0], segs[i, k, 0, 1], segs[i, k, 0, 2]
        bx, by, bz = segs[i, k, 1, 0], segs[i, k, 1, 1], segs[i, k, 1, 2]
        for m in range(M):
            hit_below = safety - _hit_margin(kind[m], tol, hit_margin) + rk
            lb, ub = _pair_bounds(
                ax,
                ay,
                az,
                bx,
                by,
                bz,
                m,
                kind,
                center,
                rot,
                half,
                radius,
                bound,
                seg_a,
                seg_b,
                free_at,
                hit_below,
            )
            if ub < hit_below:
                return COLLIDING
            open_pair = lb < free_at
            undecided[i, k, m] = open_pair
            if open_pair:
                status = AMBIGUOUS
    return status


@njit(cache=True)
def _classify_kernel(
    segs, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, out, undecided
):  # type: ignore[no-untyped-def]
    for i in range(segs.shape[0]):
        out[i] = _classify_one(
            segs, i, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided
        )


@njit(cache=True, inline="always")
def _pair_collides(segs, i, k, m, cap_radius, ob, safety, tol, hit_margin):  # type: ignore[no-untyped-def]
    """True when layer (a) proves capsule k of configuration i colliding with obstacle m."""
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    rk = cap_radius[k]
    hit_below = safety - _hit_margin(kind[m], tol, hit_margin) + rk
    a, b = segs[i, k, 0], segs[i, k, 1]
    _, ub = _pair_bounds(
        a[0], a[1], a[2], b[0], b[1], b[2], m, kind, center, rot, half, radius, bound, seg_a, seg_b,
        hit_below, hit_below,
    )  # fmt: skip
    return ub < hit_below


@njit(cache=True)
def _classify_hinted(
    segs, i, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided, hint,
    test_hint,
):  # type: ignore[no-untyped-def]  # fmt: skip
    """:func:`_classify_one` with the obstacle pair ``hint`` (k, m) tried first, self/plane last.

    The verdict and the marks in ``undecided[i]`` are the same (each pair's bounds do not
    depend on the order, and COLLIDING from any source is final); only the cost changes. A
    run of similar configurations (neighbours in the RMSE ranking) usually collides at the
    same pair, so trying the last colliding pair first usually decides with one pair instead
    of all K M obstacle pairs and the P self pairs. ``hint`` is updated to the colliding pair.
    ``test_hint=False``: the caller has already found that the hinted pair does not collide.
    """
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    K = segs.shape[1]
    M = kind.shape[0]
    hk, hm = hint[0], hint[1]
    if test_hint and 0 <= hk < K and 0 <= hm < M:
        if _pair_collides(segs, i, hk, hm, cap_radius, ob, safety, tol, hit_margin):
            return COLLIDING
    status = FREE
    for k in range(K):
        rk = cap_radius[k]
        free_at = safety + tol + rk
        ax, ay, az = segs[i, k, 0, 0], segs[i, k, 0, 1], segs[i, k, 0, 2]
        bx, by, bz = segs[i, k, 1, 0], segs[i, k, 1, 1], segs[i, k, 1, 2]
        for m in range(M):
            hit_below = safety - _hit_margin(kind[m], tol, hit_margin) + rk
            lb, ub = _pair_bounds(
                ax, ay, az, bx, by, bz, m, kind, center, rot, half, radius, bound, seg_a, seg_b,
                free_at, hit_below,
            )  # fmt: skip
            if ub < hit_below:
                hint[0], hint[1] = k, m
                return COLLIDING
            open_pair = lb < free_at
            undecided[i, k, m] = open_pair
            if open_pair:
                status = AMBIGUOUS
    if _self_plane_collides(segs, i, cap_radius, plane_checked, plane_z, self_pairs):
        return COLLIDING
    return status


@njit(cache=True)
def _self_kernel(segs, cap_radius, self_pairs, out):  # type: ignore[no-untyped-def]
    no_plane = np.zeros(segs.shape[1], dtype=np.bool_)
    for i in range(segs.shape[0]):
        out[i] = _self_plane_collides(segs, i, cap_radius, no_plane, 0.0, self_pairs)


@njit(cache=True)
def _state_kernel(  # type: ignore[no-untyped-def]
    origins, axes, cap_frame, cap_a, cap_b, q, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol,
    hit_margin,
):  # fmt: skip
    n = origins.shape[0]
    K = cap_frame.shape[0]
    M = ob[0].shape[0]
    F = np.empty((n + 1, 4, 4))
    segs = np.empty((1, K, 2, 3))
    _place_segments(origins, axes, cap_frame, cap_a, cap_b, q, F, segs)
    undecided = np.zeros((1, K, max(M, 1)), dtype=np.bool_)
    status = _classify_one(
        segs, 0, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided
    )
    touching = _self_plane_collides(segs, 0, cap_radius, plane_checked, plane_z, self_pairs)
    clear = np.empty(1)
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    _min_clearance_kernel(segs, cap_radius, kind, center, rot, half, radius, bound, seg_a, seg_b, clear)
    return status, touching, clear[0]


@njit(cache=True)
def _classify_config_kernel(  # type: ignore[no-untyped-def]
    origins, axes, cap_frame, cap_a, cap_b, q, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol,
    hit_margin, undecided,
):  # fmt: skip
    n = origins.shape[0]
    F = np.empty((n + 1, 4, 4))
    segs = np.empty((1, cap_frame.shape[0], 2, 3))
    _place_segments(origins, axes, cap_frame, cap_a, cap_b, q, F, segs)
    return _classify_one(
        segs, 0, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided
    )
