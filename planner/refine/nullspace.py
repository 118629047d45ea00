"""Regularity and the smallest joint change on the self-motion manifold of the position task.

- :func:`flange_det`: |det J| of the 6 x 6 geometric flange Jacobian (compiled; the measure
  the database prunes with ``robot.singularity_det_min``).
- :func:`minimize_joint_change`: projected-gradient steps of 0.5 |q - q_ref|^2 in the null
  space of the 3 x 6 tool-position Jacobian (a 3-dimensional self-motion manifold), each
  followed by damped-least-squares position corrections. A step is kept only if, after the
  correction, the tool point is within ``tol_m`` of the target, every joint within its
  limits, |det J| at or above ``det_min``, every clearance constraint of
  :mod:`planner.refine.clear` at or above its floor, and the distance to ``q_ref`` lower;
  otherwise it is halved (up to four times) and the loop ends when none is kept. The caller
  still checks the result (FCL where layer (a) leaves pairs open, the transition).

Units: [m], [rad]; positions in the robot base frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.collision import ObstacleSet, robot_arrays
from planner.robot import RobotModel

from .clear import ACTIVATION_M, _constraints_all, _robot_tuple, _segments_from_frames
from .dls import _axis_and_origin, _tool_and_jacobian

CORRECTION_STEPS = 4  # DLS position corrections after each null-space step
MAX_NULL_STEP_RAD = 0.3  # [rad] the largest joint change of one null-space step


@njit(cache=True)
def _flange_det(origins, axes, flange_T, q, F):  # type: ignore[no-untyped-def]
    """|det| of the (6, n) flange Jacobian at q (n,) [rad]; F (n + 1, 4, 4) is scratch.

    Linear rows: the position Jacobian of the flange point; angular rows: the joint axes.
    """
    n = origins.shape[0]
    M = np.empty((6, n))
    _tool_and_jacobian(origins, axes, flange_T, q, F, np.empty(3), M[:3])
    z = np.empty(3)
    o = np.empty(3)
    for i in range(n):
        _axis_and_origin(origins, axes, F, i, z, o)
        M[3, i], M[4, i], M[5, i] = z[0], z[1], z[2]
    return abs(np.linalg.det(M))


def flange_det(robot: RobotModel, q: np.ndarray) -> float:
    """|det J| [m^3] of the 6 x 6 geometric Jacobian at the flange for ``q`` (6,) [rad]."""
    ra = robot_arrays(robot)
    F = np.empty((robot.n_joints + 1, 4, 4))
    return float(
        _flange_det(ra.origins, ra.axes, robot.last_T_flange, np.ascontiguousarray(q, np.float64), F)
    )


@njit(cache=True)
def _dls_direction(J, e, lam):  # type: ignore[no-untyped-def]
    """J^T (J J^T + lam^2 I)^-1 e for J (3, n), e (3,): the damped least-squares step (n,)."""
    A = J @ J.T
    for r in range(3):
        A[r, r] += lam * lam
    return J.T @ np.linalg.solve(A, e)


@njit(cache=True)
def _correct(origins, axes, tool_T, q, x, lam, F, p, J):  # type: ignore[no-untyped-def]
    """CORRECTION_STEPS DLS steps of q (n,) [rad] in place toward x (3,) [m]; returns the error [m]."""
    e = np.empty(3)
    for _ in range(CORRECTION_STEPS + 1):
        _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
        for r in range(3):
            e[r] = x[r] - p[r]
        err = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        if err < 1e-7:
            break
        q += _dls_direction(J, e, lam)
    _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
    return math.sqrt((x[0] - p[0]) ** 2 + (x[1] - p[1]) ** 2 + (x[2] - p[2]) ** 2)


@njit(cache=True)
def _admissible(rb, ob, safety, flange_T, q, lower, upper, det_min, F, segs, value):  # type: ignore[no-untyped-def]
    """q (n,) within limits, |det J| >= det_min and every clearance constraint >= 0 (value (NC,))."""
    origins, axes, _, cap_frame, cap_a, cap_b, cap_radius, plane_checked, plane_z, self_pairs = rb
    for j in range(q.shape[0]):
        if q[j] < lower[j] or q[j] > upper[j]:
            return False
    if _flange_det(origins, axes, flange_T, q, F) < det_min:
        return False
    _segments_from_frames(F, cap_frame, cap_a, cap_b, segs)
    _constraints_all(segs, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, ACTIVATION_M, value)
    for c in range(value.shape[0]):
        if value[c] < 0.0:
            return False
    return True


@njit(cache=True)
def _nullspace_kernel(rb, ob, safety, flange_T, q0, q_ref, x, iters, tol, lam, lower, upper, det_min):  # type: ignore[no-untyped-def]
    """Projected-gradient descent of 0.5 |q - q_ref|^2 (q0, q_ref (n,) [rad]) keeping F(q) = x (3,) [m].

    Returns (q (n,), error [m], steps kept). See the module docstring for the acceptance rule.
    """
    origins, axes, tool_T = rb[0], rb[1], rb[2]
    n = origins.shape[0]
    K = rb[3].shape[0]
    NC = K * ob[0].shape[0] + rb[9].shape[0] + K
    F = np.empty((n + 1, 4, 4))
    p = np.empty(3)
    J = np.empty((3, n))
    segs = np.empty((K, 2, 3))
    value = np.empty(NC)
    q = q0.copy()
    _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
    err = math.sqrt((x[0] - p[0]) ** 2 + (x[1] - p[1]) ** 2 + (x[2] - p[2]) ** 2)
    dist = np.sum((q - q_ref) ** 2)
    steps = 0
    for _it in range(iters):
        _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
        g = q - q_ref
        step = _dls_direction(J, J @ g, 1e-6) - g  # -(I - J^+ J) g: the projected descent (n,)
        big = np.max(np.abs(step))
        if big < 1e-6:
            break
        alpha = min(1.0, MAX_NULL_STEP_RAD / big)
        kept = False
        for _half in range(5):
            qt = q + alpha * step
            err_t = _correct(origins, axes, tool_T, qt, x, lam, F, p, J)
            dist_t = np.sum((qt - q_ref) ** 2)
            if (
                err_t < tol
                and dist_t < dist
                and _admissible(rb, ob, safety, flange_T, qt, lower, upper, det_min, F, segs, value)
            ):
                kept = True
                break
            alpha *= 0.5
        if not kept:
            break
        q, err, dist = qt, err_t, dist_t
        steps += 1
    return q, err, steps


def minimize_joint_change(
    robot: RobotModel,
    q: np.ndarray,
    q_ref: np.ndarray,
    target: np.ndarray,
    obstacles: ObstacleSet,
    safety: float,
    *,
    tol_m: float = 1e-4,
    iters: int = 8,
    damping: float = 1e-4,
) -> tuple[np.ndarray, float, int]:
    """Move ``q`` (6,) [rad] along its self-motion manifold towards ``q_ref`` (6,) [rad].

    Args:
        target: (3,) [m] the tool point kept (base frame); obstacles: packed; safety: d_s [m].
        tol_m: every kept step ends within this of ``target`` [m].
        iters: at most this many null-space steps.
        damping: lambda [m] of the position corrections.

    Returns:
        (q (6,) [rad], tool position error [m], steps kept): ``q`` unchanged when no step is
        kept; every kept step satisfies the rule of the module docstring.
    """
    rb = _robot_tuple(robot)
    out, err, steps = _nullspace_kernel(
        rb, obstacles.packed, float(safety), robot.last_T_flange, np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(q_ref, dtype=np.float64), np.ascontiguousarray(target, dtype=np.float64),
        int(iters), float(tol_m), float(damping), robot.lower, robot.upper, float(robot.singularity_det_min),
    )  # fmt: skip
    return out, float(err), int(steps)
