"""Contiguous robot arrays and the compiled forward kinematics of the capsules.

:func:`robot_arrays` packs a :class:`planner.robot.RobotModel` once (cached per model) for the
kernels; :func:`forward` and :func:`segments` give the capsule axis segments (N, K, 2, 3) [m]
(within 1e-12 m of :func:`planner.kinematics.chain.capsule_segments`; the product is taken in
another order). The inlined kernels ``_joint_step``, ``_chain``, ``_capsule_segment`` and
``_place_segments`` are the building blocks of the compiled collision and refinement kernels.
Base frame, metres, radians.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.robot import RobotModel

from .chain import as_configurations


@dataclass(frozen=True, eq=False)
class _RobotArrays:
    origins: np.ndarray  # (n, 4, 4)
    axes: np.ndarray  # (n, 3)
    cap_frame: np.ndarray  # (K,)
    cap_a: np.ndarray  # (K, 3)
    cap_b: np.ndarray  # (K, 3)
    radius: np.ndarray  # (K,)
    plane_checked: np.ndarray  # (K,) bool
    self_pairs: np.ndarray  # (P, 2)
    last_T_tool: np.ndarray  # (4, 4)
    lever: np.ndarray  # (n,) [m] bound on |p - o_i| for capsule points moved by joint i
    cap_length: np.ndarray  # (K,)
    frame_T_capsule: np.ndarray  # (K, 4, 4) capsule frame (centred, z along b - a)


def _capsule_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    d = b - a
    L = float(np.linalg.norm(d))
    z = d / L if L > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, (a + b) / 2.0
    return T


@functools.lru_cache(maxsize=8)
def robot_arrays(robot: RobotModel) -> _RobotArrays:
    """Contiguous arrays of a robot model for the compiled kernels (cached per model)."""
    n = robot.n_joints
    trans = np.linalg.norm(robot.joint_origin[:, :3, 3], axis=1)  # (n,)
    reach = np.maximum(np.linalg.norm(robot.capsule_a, axis=1), np.linalg.norm(robot.capsule_b, axis=1))
    lever = np.zeros(n)
    for i in range(n):
        for k in range(robot.n_capsules):
            f = int(robot.capsule_frame[k])
            if f > i:
                lever[i] = max(lever[i], float(trans[i + 1 : f].sum() + reach[k]))
    c = np.ascontiguousarray
    return _RobotArrays(
        origins=c(robot.joint_origin, dtype=float),
        axes=c(robot.joint_axis, dtype=float),
        cap_frame=c(robot.capsule_frame, dtype=np.int64),
        cap_a=c(robot.capsule_a, dtype=float),
        cap_b=c(robot.capsule_b, dtype=float),
        radius=c(robot.capsule_radius, dtype=float),
        plane_checked=c(robot.plane_checked, dtype=np.bool_),
        self_pairs=c(robot.self_pairs, dtype=np.int64).reshape(-1, 2),
        last_T_tool=c(robot.last_T_tool, dtype=float),
        lever=lever,
        cap_length=np.linalg.norm(robot.capsule_b - robot.capsule_a, axis=1),
        frame_T_capsule=np.stack(
            [_capsule_frame(a, b) for a, b in zip(robot.capsule_a, robot.capsule_b, strict=True)]
        ),
    )


@njit(cache=True, inline="always")
def _joint_step(origins, axes, q, F, j):  # type: ignore[no-untyped-def]
    """F[j + 1] = F[j] @ origins[j] @ rotation(axes[j], q[j]) for rigid transforms.

    Both factors have the bottom row (0, 0, 0, 1), so only the top 3 x 4 block is multiplied.
    """
    _joint_step_cs(origins, axes, math.cos(q[j]), math.sin(q[j]), F, j)


@njit(cache=True, inline="always")
def _joint_step_cs(origins, axes, c, s, F, j):  # type: ignore[no-untyped-def]
    """:func:`_joint_step` from the joint angle's cosine ``c`` and sine ``s`` (tabulated angles)."""
    x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
    C = 1.0 - c
    r00, r01, r02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
    r10, r11, r12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
    r20, r21, r22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
    for r in range(3):
        f0, f1, f2 = F[j, r, 0], F[j, r, 1], F[j, r, 2]
        g0 = f0 * origins[j, 0, 0] + f1 * origins[j, 1, 0] + f2 * origins[j, 2, 0]
        g1 = f0 * origins[j, 0, 1] + f1 * origins[j, 1, 1] + f2 * origins[j, 2, 1]
        g2 = f0 * origins[j, 0, 2] + f1 * origins[j, 1, 2] + f2 * origins[j, 2, 2]
        F[j + 1, r, 3] = f0 * origins[j, 0, 3] + f1 * origins[j, 1, 3] + f2 * origins[j, 2, 3] + F[j, r, 3]
        F[j + 1, r, 0] = g0 * r00 + g1 * r10 + g2 * r20
        F[j + 1, r, 1] = g0 * r01 + g1 * r11 + g2 * r21
        F[j + 1, r, 2] = g0 * r02 + g1 * r12 + g2 * r22
    F[j + 1, 3, 0] = 0.0
    F[j + 1, 3, 1] = 0.0
    F[j + 1, 3, 2] = 0.0
    F[j + 1, 3, 3] = 1.0


@njit(cache=True)
def _chain(origins, axes, q, F):  # type: ignore[no-untyped-def]
    """base_T_frame for one configuration into F (n + 1, 4, 4)."""
    for r in range(4):
        for c in range(4):
            F[0, r, c] = 1.0 if r == c else 0.0
    for j in range(origins.shape[0]):
        _joint_step(origins, axes, q, F, j)


@njit(cache=True)
def _fk_kernel(origins, axes, cap_frame, cap_a, cap_b, tool_T, Q, segs, tool, tool_z):  # type: ignore[no-untyped-def]
    """For each configuration of Q (N, n) [rad]: segs (N, K, 2, 3), tool (N, 3) [m], tool_z (N, 3)."""
    N = Q.shape[0]
    n = origins.shape[0]
    K = cap_frame.shape[0]
    F = np.empty((n + 1, 4, 4))
    for i in range(N):
        _chain(origins, axes, Q[i], F)
        row = segs[i : i + 1]
        for k in range(K):
            _capsule_segment(F, cap_frame, cap_a, cap_b, k, row)
        for r in range(3):
            p = F[n, r, 3]
            zz = 0.0
            for c in range(3):
                p += F[n, r, c] * tool_T[c, 3]
                zz += F[n, r, c] * tool_T[c, 2]
            tool[i, r] = p
            tool_z[i, r] = zz


def _fast_configurations(q: object, n: int) -> np.ndarray:
    """as_configurations, with a shortcut for arrays that are already float64 and finite-shaped."""
    if isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape[-1:] == (n,) and q.ndim in (1, 2):
        Q = q if q.ndim == 2 else q[None]
        if np.isfinite(Q).all():
            return np.ascontiguousarray(Q)
    return as_configurations(q, n)


def forward(robot: RobotModel, q: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compiled FK: capsule segments (N, K, 2, 3) [m], tool points (N, 3) [m], tool z axes (N, 3).

    Within 1e-12 m of :func:`planner.kinematics.chain.capsule_segments` and ``tool_transform``.
    """
    Q = _fast_configurations(q, robot.n_joints)
    ra = robot_arrays(robot)
    N, K = Q.shape[0], robot.n_capsules
    segs = np.empty((N, K, 2, 3))
    tool = np.empty((N, 3))
    tool_z = np.empty((N, 3))
    _fk_kernel(ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, ra.last_T_tool, Q, segs, tool, tool_z)
    return segs, tool, tool_z


def segments(robot: RobotModel, q: object) -> np.ndarray:
    """Capsule axis segments (N, K, 2, 3) [m] of configurations ``q`` (compiled FK)."""
    return forward(robot, q)[0]


@njit(cache=True, inline="always")
def _capsule_segment(F, cap_frame, cap_a, cap_b, k, segs):  # type: ignore[no-untyped-def]
    """segs[0, k] = the axis end points of capsule k from the frames F."""
    f = cap_frame[k]
    for r in range(3):
        sa = F[f, r, 3]
        sb = F[f, r, 3]
        for c in range(3):
            sa += F[f, r, c] * cap_a[k, c]
            sb += F[f, r, c] * cap_b[k, c]
        segs[0, k, 0, r] = sa
        segs[0, k, 1, r] = sb


@njit(cache=True, inline="always")
def _place_segments(origins, axes, cap_frame, cap_a, cap_b, q, F, segs):  # type: ignore[no-untyped-def]
    """F (n + 1, 4, 4) = base_T_frame of q (n,) [rad], and segs[0] (K, 2, 3) [m] = its capsule axes."""
    _chain(origins, axes, q, F)
    for k in range(cap_frame.shape[0]):
        _capsule_segment(F, cap_frame, cap_a, cap_b, k, segs)
