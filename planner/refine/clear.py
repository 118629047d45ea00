"""Collision-aware refinement (:func:`refine_clear`): the position task with clearance constraints.

See :mod:`planner.refine` for the method. Units: [m], [rad].
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numba import njit

from planner.collision import ObstacleSet, _capsule_segment, _chain, _pair_bounds, robot_arrays
from planner.geometry import segment_segment
from planner.robot import RobotModel

from .dls import _tool_and_jacobian

ACTIVATION_M = 0.02  # [m] constraints farther than this above their floor are ignored
FD_STEP_RAD = 1e-5  # [rad] forward-difference step of the constraint gradients
GOAL_M = 1e-3  # [m] a pushed-out capsule-obstacle pair is sent this far above d_s
SELF_PLANE_GOAL_M = 1e-3  # [m] the same for self pairs and the mounting plane
MAX_POSITION_STEP_M = 0.02  # [m] the position error one step corrects at most
MAX_JOINT_STEP_RAD = 0.2  # [rad] the largest joint change of one step
STALL_RATIO = 0.8  # two steps in a row keeping more than this share of the merit end the loop


@njit(cache=True, inline="always")
def _segments_from_frames(F, cap_frame, cap_a, cap_b, segs):  # type: ignore[no-untyped-def]
    """segs (K, 2, 3): every capsule's axis end points from the frames F."""
    K = cap_frame.shape[0]
    one = segs.reshape((1, K, 2, 3))
    for k in range(K):
        _capsule_segment(F, cap_frame, cap_a, cap_b, k, one)


@njit(cache=True, inline="always")
def _obstacle_value(
    segs, k, m, cap_radius, kind, center, rot, half, radius, bound, seg_a, seg_b, safety, cutoff
):  # type: ignore[no-untyped-def]
    """Layer (a)'s lower bound for capsule k and obstacle m, minus r_k and d_s [m]."""
    rk = cap_radius[k]
    a, b = segs[k, 0], segs[k, 1]
    lb, _ = _pair_bounds(
        a[0], a[1], a[2], b[0], b[1], b[2], m, kind, center, rot, half, radius, bound, seg_a, seg_b,
        cutoff + rk + safety, -math.inf,
    )  # fmt: skip
    return lb - rk - safety


@njit(cache=True, inline="always")
def _self_value(segs, u, v, cap_radius, cutoff):  # type: ignore[no-untyped-def]
    """Distance [m] between capsules u and v, or a lower bound of it when that is >= cutoff."""
    a0, a1, a2 = segs[u, 0, 0], segs[u, 0, 1], segs[u, 0, 2]
    b0, b1, b2 = segs[u, 1, 0], segs[u, 1, 1], segs[u, 1, 2]
    e0, e1, e2 = segs[v, 0, 0], segs[v, 0, 1], segs[v, 0, 2]
    f0, f1, f2 = segs[v, 1, 0], segs[v, 1, 1], segs[v, 1, 2]
    # Far apart (most pairs): |midpoints| - half lengths bounds the distance from below.
    mx, my, mz = 0.5 * (a0 + b0 - e0 - f0), 0.5 * (a1 + b1 - e1 - f1), 0.5 * (a2 + b2 - e2 - f2)
    hu = 0.5 * math.sqrt((b0 - a0) ** 2 + (b1 - a1) ** 2 + (b2 - a2) ** 2)
    hv = 0.5 * math.sqrt((f0 - e0) ** 2 + (f1 - e1) ** 2 + (f2 - e2) ** 2)
    lb = math.sqrt(mx * mx + my * my + mz * mz) - hu - hv - cap_radius[u] - cap_radius[v]
    if lb >= cutoff:
        return lb
    return segment_segment(a0, a1, a2, b0, b1, b2, e0, e1, e2, f0, f1, f2) - cap_radius[u] - cap_radius[v]


@njit(cache=True, inline="always")
def _plane_value(segs, k, cap_radius, plane_checked, plane_z):  # type: ignore[no-untyped-def]
    if not plane_checked[k]:
        return math.inf
    return min(segs[k, 0, 2], segs[k, 1, 2]) - cap_radius[k] - plane_z


@njit(cache=True, inline="always")
def _constraint(c, segs, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, cutoff):  # type: ignore[no-untyped-def]
    """Value [m] of constraint c above its floor (>= cutoff when it is farther than that).

    c < K M: capsule k = c // M and obstacle m = c % M, layer (a)'s lower bound - r_k - d_s;
    then the P self pairs (capsule distance, or a lower bound of it when that is >= cutoff); then
    the K capsules' height above the plane (+inf for capsules that are not plane-checked).
    One constraint (the gradients of the few near ones); :func:`_constraints_all` for all.
    """
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    K = segs.shape[0]
    M = kind.shape[0]
    P = self_pairs.shape[0]
    if c < K * M:
        return _obstacle_value(
            segs,
            c // M,
            c % M,
            cap_radius,
            kind,
            center,
            rot,
            half,
            radius,
            bound,
            seg_a,
            seg_b,
            safety,
            cutoff,
        )
    c -= K * M
    if c < P:
        return _self_value(segs, self_pairs[c, 0], self_pairs[c, 1], cap_radius, cutoff)
    return _plane_value(segs, c - P, cap_radius, plane_checked, plane_z)


@njit(cache=True, inline="always")
def _constraints_all(segs, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, cutoff, value):  # type: ignore[no-untyped-def]
    """value[c] = :func:`_constraint` (c, ...) for every c, in one loop per kind of constraint.

    The same numbers as :func:`_constraint`; the obstacle arrays are unpacked once, not
    once per constraint.
    """
    kind, center, rot, half, radius, bound, seg_a, seg_b = ob
    K = segs.shape[0]
    M = kind.shape[0]
    P = self_pairs.shape[0]
    for k in range(K):
        for m in range(M):
            value[k * M + m] = _obstacle_value(
                segs, k, m, cap_radius, kind, center, rot, half, radius, bound, seg_a, seg_b, safety, cutoff
            )
    for c in range(P):
        value[K * M + c] = _self_value(segs, self_pairs[c, 0], self_pairs[c, 1], cap_radius, cutoff)
    for k in range(K):
        value[K * M + P + k] = _plane_value(segs, k, cap_radius, plane_checked, plane_z)


@njit(cache=True)
def _cholesky_solve(H, rhs, n):  # type: ignore[no-untyped-def]
    """Solve H x = rhs for the leading n x n block of a symmetric positive definite H."""
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def _evaluate(q, x, rb, ob, safety, cutoff, goals, F, p, J, segs, value):  # type: ignore[no-untyped-def]
    """Tool point, Jacobian and every constraint value at q; returns (error [m], merit).

    merit = error^2 + the squared shortfalls of the constraints below their goals.
    """
    origins, axes, tool_T, cap_frame, cap_a, cap_b, cap_radius, plane_checked, plane_z, self_pairs = rb
    K = cap_frame.shape[0]
    KM = K * ob[0].shape[0]
    _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
    _segments_from_frames(F, cap_frame, cap_a, cap_b, segs)
    ex, ey, ez = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    err2 = ex * ex + ey * ey + ez * ez
    merit = err2
    _constraints_all(segs, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, cutoff, value)
    for c in range(value.shape[0]):
        short = goals[0 if c < KM else 1] - value[c]
        if short > 0.0:
            merit += short * short
    return math.sqrt(err2), merit


@njit(cache=True)
def _refine_clear_kernel(  # type: ignore[no-untyped-def]
    rb, ob, safety, q0, x, joints, iters, tol, lam, goals, activation, max_step_m, max_dq, lower, upper,
):  # fmt: skip
    """Collision-aware DLS (see the module docstring); returns (q, error [m], clear, steps, margin [m]).

    ``rb``: the robot arrays (origins, axes, tool_T, cap_frame, cap_a, cap_b, cap_radius,
    plane_checked, plane_z, self_pairs). ``goals``: (obstacle pairs, self pairs and plane)
    [m] above their floors. ``clear``: at the returned q every constraint is at or above its
    floor and every joint within [lower, upper]. ``joints``: the active joint indices
    (int64). Steps: the
    position error is clipped to ``max_step_m`` [m], a constraint's push to 10 mm, the joint
    step to ``max_dq`` [rad]; a step that does not lower the merit (error^2 + squared
    shortfalls below the goals) is halved, up to four times, and the loop ends when none does.
    """
    origins, axes, _, cap_frame, cap_a, cap_b, cap_radius, plane_checked, plane_z, self_pairs = rb
    n = origins.shape[0]
    K = cap_frame.shape[0]
    KM = K * ob[0].shape[0]
    NC = KM + self_pairs.shape[0] + K
    na = joints.shape[0]
    q = q0.copy()
    F = np.empty((n + 1, 4, 4))
    p = np.empty(3)
    J = np.empty((3, n))
    segs = np.empty((K, 2, 3))
    value = np.empty(NC)
    qt = np.empty(n)
    Jt = np.empty((3, n))
    pt = np.empty(3)
    segs_t = np.empty((K, 2, 3))
    value_t = np.empty(NC)
    near = np.empty(NC, dtype=np.int64)
    grad = np.empty((NC, na))
    in_set = np.zeros(NC, dtype=np.bool_)
    H = np.empty((na, na))
    rhs = np.empty(na)
    qh = np.empty(n)
    Fh = np.empty((n + 1, 4, 4))
    segs_h = np.empty((K, 2, 3))
    err, merit = _evaluate(q, x, rb, ob, safety, activation, goals, F, p, J, segs, value)
    clear = False
    steps = stalls = 0
    for _it in range(iters + 1):
        clear = True
        for j in range(n):
            if q[j] < lower[j] or q[j] > upper[j]:
                clear = False
        n_near = 0
        for c in range(NC):
            if value[c] < 0.0:
                clear = False
            if value[c] < activation:
                near[n_near] = c
                n_near += 1
        if (err < tol and clear) or steps == iters:
            break
        # gradients of the near constraints w.r.t. the active joints, by forward differences
        # (value[c] < activation was computed to full precision: no early stop)
        for a in range(na):
            j = joints[a]
            for i in range(n):
                qh[i] = q[i]
            qh[j] += FD_STEP_RAD
            _chain(origins, axes, qh, Fh)
            _segments_from_frames(Fh, cap_frame, cap_a, cap_b, segs_h)
            for r in range(n_near):
                c = near[r]
                vh = _constraint(
                    c, segs_h, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, math.inf
                )
                grad[c, a] = (vh - value[c]) / FD_STEP_RAD
        ex, ey, ez = x[0] - p[0], x[1] - p[1], x[2] - p[2]
        scale = min(1.0, max_step_m / max(err, 1e-300))
        for r in range(n_near):
            c = near[r]
            in_set[c] = value[c] < goals[0 if c < KM else 1]
        dq = np.zeros(na)
        for _round in range(4):
            for r in range(na):
                jr = joints[r]
                for cc in range(na):
                    jc = joints[cc]
                    H[r, cc] = J[0, jr] * J[0, jc] + J[1, jr] * J[1, jc] + J[2, jr] * J[2, jc]
                H[r, r] += lam * lam
                rhs[r] = (J[0, jr] * ex + J[1, jr] * ey + J[2, jr] * ez) * scale
            for r in range(n_near):
                c = near[r]
                if not in_set[c]:
                    continue
                want = min(goals[0 if c < KM else 1] - value[c], 0.01)
                for a in range(na):
                    for b in range(na):
                        H[a, b] += grad[c, a] * grad[c, b]
                    rhs[a] += grad[c, a] * want
            dq = _cholesky_solve(H, rhs, na)
            added = False
            for r in range(n_near):
                c = near[r]
                if in_set[c]:
                    continue
                pred = value[c]
                for a in range(na):
                    pred += grad[c, a] * dq[a]
                if pred < goals[0 if c < KM else 1]:
                    in_set[c] = True
                    added = True
            if not added:
                break
        for r in range(n_near):
            in_set[near[r]] = False
        big = 0.0
        for a in range(na):
            big = max(big, abs(dq[a]))
        alpha = min(1.0, max_dq / max(big, 1e-300))
        accepted = False
        for _half in range(5):
            for i in range(n):
                qt[i] = q[i]
            for a in range(na):
                qt[joints[a]] += alpha * dq[a]
            err_t, merit_t = _evaluate(qt, x, rb, ob, safety, activation, goals, F, pt, Jt, segs_t, value_t)
            if merit_t < merit:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:  # no step lowers the merit: stop at q (p, J, segs, value still hold it)
            break
        # Stalled: converging steps remove most of the merit (quadratic convergence); two
        # steps in a row that remove less than STALL_RATIO mean a compromise between the
        # position and a constraint, which more steps will not undo.
        stalls = stalls + 1 if merit_t > STALL_RATIO * merit else 0
        q, qt = qt, q
        p, pt = pt, p
        J, Jt = Jt, J
        segs, segs_t = segs_t, segs
        value, value_t = value_t, value
        err, merit = err_t, merit_t
        steps += 1
        if stalls >= 2:
            break
    clear = True
    for j in range(n):
        if q[j] < lower[j] or q[j] > upper[j]:
            clear = False
    margin = activation
    for c in range(NC):
        if value[c] < 0.0:
            clear = False
        if c < KM and value[c] < margin:
            margin = value[c]
    return q, err, clear, steps, margin


@functools.lru_cache(maxsize=64)
def _joint_index(joints: tuple[int, ...]) -> np.ndarray:
    out = np.array(joints, dtype=np.int64)
    out.setflags(write=False)
    return out


def refine_clear(
    robot: RobotModel,
    q: np.ndarray,
    target: np.ndarray,
    obstacles: ObstacleSet,
    safety: float,
    *,
    tol_m: float = 1e-4,
    iters: int = 20,
    damping: float = 1e-3,
    goal_m: float = GOAL_M,
    joints: tuple[int, ...] = (0, 1, 2, 3, 4),
) -> tuple[np.ndarray, float, bool, int, float]:
    """Bring the tool point of ``q`` (6,) [rad] onto ``target`` (3,) [m] while keeping clear.

    Args:
        obstacles: packed obstacles; safety: d_s [m] (both validated by the caller).
        tol_m: stop once the tool position error is below this [m] and everything is clear.
        iters: at most this many steps.
        damping: lambda [m] of the steps.
        goal_m: clearance [m] above d_s that a pushed-out capsule-obstacle pair is sent to.
        joints: the joints moved (0-based; theta6 never moves the tool point).

    Returns:
        (q (6,) [rad], tool position error [m], clear, steps, margin): ``clear`` when every
        capsule-obstacle lower bound is >= d_s, no self pair overlaps, every plane-checked
        capsule is above the mounting plane and every joint is within its limits at the
        returned q (a claim of the conservative layer). ``margin`` [m]: the smallest
        capsule-obstacle lower bound minus radius minus d_s at q (``ACTIVATION_M`` when
        every pair is farther); ``clear`` with ``margin >= TOL_M`` is layer (a)'s FREE
        verdict, which FCL cannot overturn (:func:`planner.collision.free_config` would
        return True without asking it).
    """
    rb = _robot_tuple(robot)
    out, err, clear, steps, margin = _refine_clear_kernel(
        rb, obstacles.packed, float(safety), np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(target, dtype=np.float64), _joint_index(joints), int(iters), float(tol_m),
        float(damping), _goals(float(goal_m)), ACTIVATION_M, MAX_POSITION_STEP_M, MAX_JOINT_STEP_RAD,
        robot.lower, robot.upper,
    )  # fmt: skip
    return out, float(err), bool(clear), int(steps), float(margin)


@functools.lru_cache(maxsize=8)
def _robot_tuple(robot: RobotModel) -> tuple[Any, ...]:
    ra = robot_arrays(robot)
    return (
        ra.origins, ra.axes, ra.last_T_tool, ra.cap_frame, ra.cap_a, ra.cap_b, ra.radius, ra.plane_checked,
        float(robot.mounting_plane_z), ra.self_pairs,
    )  # fmt: skip


@functools.lru_cache(maxsize=16)
def _goals(goal_m: float) -> np.ndarray:
    out = np.array([goal_m, SELF_PLANE_GOAL_M])
    out.setflags(write=False)
    return out
