"""Plain damped least squares on the tool position (:func:`refine_configuration`); no obstacles.

The tool point and its Jacobian (:func:`_tool_and_jacobian`) are shared with
:mod:`planner.refine.clear`. Units: [m], [rad].
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from planner.collision import _chain, robot_arrays
from planner.robot import RobotModel


@njit(cache=True, inline="always")
def _axis_and_origin(origins, axes, F, i, z, o):  # type: ignore[no-untyped-def]
    """Joint i's axis z (3,) and origin o (3,) in the base frame from the link frames F (n + 1, 4, 4):
    its frame before its rotation is F[i] @ origins[i] (origins (n, 4, 4), axes (n, 3))."""
    for r in range(3):
        o[r] = F[i, r, 3]
        z[r] = 0.0
        for c in range(3):
            o[r] += F[i, r, c] * origins[i, c, 3]
        for c in range(3):
            rc = 0.0
            for k in range(3):
                rc += F[i, r, k] * origins[i, k, c]
            z[r] += rc * axes[i, c]


@njit(cache=True)
def _tool_and_jacobian(origins, axes, tool_T, q, F, p, J):  # type: ignore[no-untyped-def]
    n = origins.shape[0]
    _chain(origins, axes, q, F)
    for r in range(3):
        s = F[n, r, 3]
        for c in range(3):
            s += F[n, r, c] * tool_T[c, 3]
        p[r] = s
    z = np.empty(3)
    o = np.empty(3)
    for i in range(n):
        _axis_and_origin(origins, axes, F, i, z, o)
        vx, vy, vz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
        J[0, i] = z[1] * vz - z[2] * vy
        J[1, i] = z[2] * vx - z[0] * vz
        J[2, i] = z[0] * vy - z[1] * vx


@njit(cache=True)
def _refine_kernel(origins, axes, tool_T, q0, x, active, iters, tol, lam):  # type: ignore[no-untyped-def]
    """Damped least squares on the joints where ``active`` is True; returns (q, error [m], steps)."""
    n = origins.shape[0]
    q = q0.copy()
    F = np.empty((n + 1, 4, 4))
    p = np.empty(3)
    J = np.empty((3, n))
    err = 0.0
    steps = 0
    for it in range(iters + 1):
        _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
        ex, ey, ez = x[0] - p[0], x[1] - p[1], x[2] - p[2]
        err = math.sqrt(ex * ex + ey * ey + ez * ez)
        if err < tol or it == iters:
            break
        # A = J J^T + lam^2 I (3x3, symmetric), solve A w = e, dq = J^T w
        A = np.empty((3, 3))
        for r in range(3):
            for c in range(3):
                s = 0.0
                for k in range(n):
                    if active[k]:
                        s += J[r, k] * J[c, k]
                A[r, c] = s + (lam * lam if r == c else 0.0)
        det = (
            A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
        )
        if abs(det) < 1e-300:
            break
        w0 = (
            ex * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (ey * A[2, 2] - A[1, 2] * ez)
            + A[0, 2] * (ey * A[2, 1] - A[1, 1] * ez)
        ) / det
        w1 = (
            A[0, 0] * (ey * A[2, 2] - A[1, 2] * ez)
            - ex * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * ez - ey * A[2, 0])
        ) / det
        w2 = (
            A[0, 0] * (A[1, 1] * ez - ey * A[2, 1])
            - A[0, 1] * (A[1, 0] * ez - ey * A[2, 0])
            + ex * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
        ) / det
        for k in range(n):
            if active[k]:
                q[k] += J[0, k] * w0 + J[1, k] * w1 + J[2, k] * w2
        steps += 1
    return q, err, steps


@functools.lru_cache(maxsize=64)
def _joint_mask(n: int, joints: tuple[int, ...]) -> np.ndarray:
    mask = np.zeros(n, dtype=np.bool_)
    mask[list(joints)] = True
    mask.setflags(write=False)
    return mask


def refine_configuration(
    robot: RobotModel,
    q: np.ndarray,
    target: np.ndarray,
    *,
    tol_m: float = 1e-4,
    iters: int = 8,
    damping: float = 1e-3,
    joints: tuple[int, ...] = (0, 1, 2, 3, 4),
) -> tuple[np.ndarray, float]:
    """Damped-least-squares steps on ``joints`` (0-based; default 1-5) toward ``target`` (3,) [m].

    theta6 is never moved by default (it does not move the tool point).

    Returns:
        (q (6,) [rad], tool position error [m]).
    """
    ra = robot_arrays(robot)
    out, err, _ = _refine_kernel(
        ra.origins,
        ra.axes,
        ra.last_T_tool,
        np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(target, dtype=np.float64),
        _joint_mask(robot.n_joints, joints),
        int(iters),
        float(tol_m),
        float(damping),
    )
    return out, float(err)


@njit(cache=True)
def _pinv_kernel(origins, axes, tool_T, q0, x, iters, tol):  # type: ignore[no-untyped-def]
    """Up to ``iters`` steps q += J^+(q) (x - F(q)), stopping once |x - F(q)| < tol [m]."""
    n = origins.shape[0]
    q = q0.copy()
    F = np.empty((n + 1, 4, 4))
    p = np.empty(3)
    J = np.empty((3, n))
    err = np.empty(3)
    for _ in range(iters):
        _tool_and_jacobian(origins, axes, tool_T, q, F, p, J)
        for r in range(3):
            err[r] = x[r] - p[r]
        if math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]) < tol:
            break
        q += np.linalg.pinv(J) @ err
    return q


def pseudo_inverse_steps(
    robot: RobotModel, q: np.ndarray, target: np.ndarray, iters: int, tol_m: float = 1e-5
) -> np.ndarray:
    """The paper's eq. 5, iterated: q <- q + J^+(q) (target - F(q)) on all joints, at most
    ``iters`` times, until the tool point of ``q`` (6,) [rad] is within ``tol_m`` of ``target``
    (3,) [m]. Compiled; the same steps as numpy's ``pinv`` of :func:`planner.kinematics.jacobian`
    (SVD pseudo-inverse). No joint limits (the caller clips)."""
    ra = robot_arrays(robot)
    return _pinv_kernel(
        ra.origins, ra.axes, ra.last_T_tool, np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(target, dtype=np.float64), int(iters), float(tol_m),
    )  # fmt: skip
