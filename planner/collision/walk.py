"""The compiled walks along a straight joint-space motion q0 -> q1.

``_motion_kernel`` steps so that no capsule-axis point moves more than ``max_step`` between
samples and classifies each sample with layer (a) (``_walk_sample`` skips the checks an
earlier sample's clearance already proves); ``_coarse_kernel`` classifies a few evenly spread
samples for a cheap proof of a collision. The Python API is :mod:`planner.collision.motion`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.geometry import segment_segment
from planner.kinematics.capsules import _capsule_segment, _chain, _place_segments

from .bounds import AMBIGUOUS, COLLIDING, FREE, _classify_hinted, _hit_margin, _pair_bounds, _pair_collides

UNFINISHED = 3  # a budgeted motion walk stopped before deciding


@njit(cache=True)
def _walk_sample(  # type: ignore[no-untyped-def]
    segs, i, step, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin,
    next_plane, next_self, next_obs,
):  # fmt: skip
    """Verdict of walk sample i; skips every check whose clearance at an earlier sample proves it.

    Between consecutive samples no capsule-axis point moves more than ``step``, so a clearance
    c seen at sample i still holds, reduced by s * step (obstacle, plane) or 2 s * step (two
    moving capsules), at sample i + s. ``next_*`` hold the first sample index that needs a
    fresh check.
    """
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    K = segs.shape[1]
    M = kind.shape[0]
    for k in range(K):
        if plane_checked[k] and next_plane[k] <= i:
            c = min(segs[0, k, 0, 2], segs[0, k, 1, 2]) - cap_radius[k] - plane_z
            if c < 0.0:
                return COLLIDING
            next_plane[k] = i + int(c / step) + 1
    for p in range(self_pairs.shape[0]):
        if next_self[p] > i:
            continue
        u, v = self_pairs[p, 0], self_pairs[p, 1]
        a, b, e, f = segs[0, u, 0], segs[0, u, 1], segs[0, v, 0], segs[0, v, 1]
        c = segment_segment(a[0], a[1], a[2], b[0], b[1], b[2], e[0], e[1], e[2], f[0], f[1], f[2])
        c -= cap_radius[u] + cap_radius[v]
        if c < 0.0:
            return COLLIDING
        next_self[p] = i + int(c / (2.0 * step)) + 1
    status = FREE
    for k in range(K):
        rk = cap_radius[k]
        free_at = safety + tol + rk
        ax, ay, az = segs[0, k, 0, 0], segs[0, k, 0, 1], segs[0, k, 0, 2]
        bx, by, bz = segs[0, k, 1, 0], segs[0, k, 1, 1], segs[0, k, 1, 2]
        for m in range(M):
            if next_obs[k, m] > i:
                continue
            hit_below = safety - _hit_margin(kind[m], tol, hit_margin) + rk
            lb, ub = _pair_bounds(
                ax, ay, az, bx, by, bz, m, kind, center, rot, half, radius, bound, seg_a, seg_b,
                free_at + 16.0 * step, hit_below,
            )  # fmt: skip
            if ub < hit_below:
                return COLLIDING
            if lb < free_at:
                status = AMBIGUOUS
            else:
                next_obs[k, m] = i + int((lb - free_at) / step) + 1
    return status


@njit(cache=True)
def _motion_kernel(  # type: ignore[no-untyped-def]
    origins, axes, cap_frame, cap_a, cap_b, lever, q0, q1, t_start, check_first, max_step, checks,
    cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, ts_out, n_coarse,
    max_samples, visited,
):  # fmt: skip
    """Walk q0 -> q1 from t_start in steps that move no capsule-axis point more than max_step.

    Step bound: the speed of a point p is at most sum_i |dq_i| dist(p, axis_i). Over a step
    of length h from t0, dist(p, axis_i) <= R_i(t0) + (t - t0) S_i, where R_i(t0) is the
    largest distance of a capsule end on a frame after joint i from joint i's axis (the
    distance to an axis is convex, so segment ends bound it) and S_i = sum_{j>i} |dq_j|
    lever_j bounds how fast the downstream joints change it (joints up to i move p and the
    axis rigidly together). So the travel is <= h sum|dq_i|R_i + h^2/2 sum|dq_i|S_i <= max_step.

    With ``checks`` every sample is classified (:func:`_walk_sample`, which skips the checks
    an earlier sample's clearance already proves) and the walk stops at the first sample
    that is not FREE. Before walking, ``n_coarse`` evenly spread samples are classified (the
    middle first, in bit-reversed order) and the first COLLIDING one is returned at once (a
    motion through an obstacle is rejected without the walk). Every classified sample adds
    one to ``visited[0]``; when it reaches ``max_samples`` (> 0) the walk stops with
    UNFINISHED. Returns (status, t, samples written into ts_out or -1 on overflow).
    """
    n = origins.shape[0]
    K = cap_frame.shape[0]
    M = ob[0].shape[0]
    dq = np.empty(n)
    adq = np.empty(n)
    for j in range(n):
        dq[j] = q1[j] - q0[j]
        adq[j] = abs(dq[j])
    S = np.zeros(n)
    for i in range(n):
        for j in range(i + 1, n):
            S[i] += adq[j] * lever[j]
    quad = 0.0
    for i in range(n):
        quad += 0.5 * adq[i] * S[i]
    F = np.empty((n + 1, 4, 4))
    segs = np.empty((1, K, 2, 3))
    undecided = np.zeros((1, K, max(M, 1)), dtype=np.bool_)
    q = np.empty(n)
    hint = np.full(2, -1, dtype=np.int64)
    n_c = n_coarse if checks else 0
    bits = 0
    while (1 << bits) < n_c:
        bits += 1
    for r in range(1 << bits if n_c > 0 else 0):
        c = 0
        for b in range(bits):  # bit reversal of r: 0, P/2, P/4, 3P/4, ...
            c |= ((r >> b) & 1) << (bits - 1 - b)
        if c >= n_c:
            continue
        tc = (c + 0.5) / n_c
        for j in range(n):
            q[j] = q0[j] + tc * dq[j]
        _place_segments(origins, axes, cap_frame, cap_a, cap_b, q, F, segs)
        status = _classify_hinted(
            segs, 0, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided,
            hint, True,
        )  # fmt: skip
        visited[0] += 1
        if status == COLLIDING:
            return status, tc, 0
    next_plane = np.zeros(K, dtype=np.int64)
    next_self = np.zeros(self_pairs.shape[0], dtype=np.int64)
    next_obs = np.zeros((K, max(M, 1)), dtype=np.int64)
    t = t_start
    count = 0
    first = True
    while True:
        for j in range(n):
            q[j] = q0[j] + t * dq[j]
        _place_segments(origins, axes, cap_frame, cap_a, cap_b, q, F, segs)
        if count < ts_out.shape[0]:
            ts_out[count] = t
        if checks and (check_first or not first):
            if max_samples > 0 and visited[0] >= max_samples:
                return UNFINISHED, t, count if count <= ts_out.shape[0] else -1
            status = _walk_sample(
                segs, count, max_step, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol,
                hit_margin, next_plane, next_self, next_obs,
            )  # fmt: skip
            visited[0] += 1
            if status != FREE:
                return status, t, count + 1 if count < ts_out.shape[0] else -1
        count += 1
        first = False
        if t >= 1.0:
            return FREE, 1.0, count if count <= ts_out.shape[0] else -1
        lin = 0.0
        for i in range(n):
            if adq[i] == 0.0:
                continue
            # joint i's axis: origin o and direction z of F[i] @ origins[i]
            o0 = (
                F[i, 0, 3]
                + F[i, 0, 0] * origins[i, 0, 3]
                + F[i, 0, 1] * origins[i, 1, 3]
                + F[i, 0, 2] * origins[i, 2, 3]
            )
            o1 = (
                F[i, 1, 3]
                + F[i, 1, 0] * origins[i, 0, 3]
                + F[i, 1, 1] * origins[i, 1, 3]
                + F[i, 1, 2] * origins[i, 2, 3]
            )
            o2 = (
                F[i, 2, 3]
                + F[i, 2, 0] * origins[i, 0, 3]
                + F[i, 2, 1] * origins[i, 1, 3]
                + F[i, 2, 2] * origins[i, 2, 3]
            )
            z0 = z1 = z2 = 0.0
            for c in range(3):
                w0 = (
                    F[i, 0, 0] * origins[i, 0, c]
                    + F[i, 0, 1] * origins[i, 1, c]
                    + F[i, 0, 2] * origins[i, 2, c]
                )
                w1 = (
                    F[i, 1, 0] * origins[i, 0, c]
                    + F[i, 1, 1] * origins[i, 1, c]
                    + F[i, 1, 2] * origins[i, 2, c]
                )
                w2 = (
                    F[i, 2, 0] * origins[i, 0, c]
                    + F[i, 2, 1] * origins[i, 1, c]
                    + F[i, 2, 2] * origins[i, 2, c]
                )
                z0 += w0 * axes[i, c]
                z1 += w1 * axes[i, c]
                z2 += w2 * axes[i, c]
            R = 0.0
            for k in range(K):
                if cap_frame[k] <= i:
                    continue
                for e in range(2):
                    vx = segs[0, k, e, 0] - o0
                    vy = segs[0, k, e, 1] - o1
                    vz = segs[0, k, e, 2] - o2
                    along = vx * z0 + vy * z1 + vz * z2
                    d2 = vx * vx + vy * vy + vz * vz - along * along
                    R = max(R, math.sqrt(max(d2, 0.0)))
            lin += adq[i] * R
        if quad > 0.0:
            h = 2.0 * max_step / (lin + math.sqrt(lin * lin + 4.0 * quad * max_step))
        elif lin > 0.0:
            h = max_step / lin
        else:
            h = 1.0
        t = min(1.0, t + h)


@njit(cache=True)
def _coarse_kernel(
    origins, axes, cap_frame, cap_a, cap_b, cap_radius, ob, q0, q1, safety, tol, hit_margin, n
):  # type: ignore[no-untyped-def]
    """(a sample proves a collision, samples classified) for n samples of q0 -> q1.

    Obstacle pairs only (self and plane collisions are left to the full walk); a sample's
    capsules are tested as they are placed, and the first pair layer (a) proves colliding
    ends the walk.
    """
    nj = origins.shape[0]
    K = cap_frame.shape[0]
    M = ob[0].shape[0]
    F = np.empty((nj + 1, 4, 4))
    segs = np.empty((1, K, 2, 3))
    q = np.empty(nj)
    bits = 0
    while (1 << bits) < n:
        bits += 1
    used = 0
    for r in range(1 << bits):
        c = 0
        for b in range(bits):  # bit reversal of r: the middle first, then the quarters, ...
            c |= ((r >> b) & 1) << (bits - 1 - b)
        if c >= n:
            continue
        tc = (c + 0.5) / n
        for j in range(nj):
            q[j] = q0[j] + tc * (q1[j] - q0[j])
        used += 1
        _chain(origins, axes, q, F)
        for k in range(K):
            _capsule_segment(F, cap_frame, cap_a, cap_b, k, segs)
            for m in range(M):
                if _pair_collides(segs, 0, k, m, cap_radius, ob, safety, tol, hit_margin):
                    return True, used
    return False, used
