"""Batched forward kinematics and the tool-point Jacobian. Pure numpy, no I/O.

Every function takes joint configurations ``q`` as (N, n) [rad] (a single (n,) vector is
accepted and treated as N = 1) and returns arrays with that leading batch axis. Positions
are in the robot base frame [m]; transforms are ``base_T_frame`` 4x4 matrices.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput
from planner.robot import RobotModel


def as_configurations(q: object, n_joints: int, name: str = "q") -> np.ndarray:
    """Validate joint configurations and return them as a float64 (N, n_joints) array.

    Raises:
        InvalidInput: wrong shape or non-finite values; the message names ``name``.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_joints:
        raise InvalidInput(f"{name} must have shape ({n_joints},) or (N, {n_joints}); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (no NaN or inf)")
    return arr


def axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Homogeneous rotations (M, 4, 4) about a unit ``axis`` (3,) by ``angles`` (M,) [rad]."""
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    c, s = np.cos(angles), np.sin(angles)
    x, y, z = axis
    C = 1.0 - c
    T = np.zeros((angles.size, 4, 4))
    T[:, 0, 0] = c + x * x * C
    T[:, 0, 1] = x * y * C - z * s
    T[:, 0, 2] = x * z * C + y * s
    T[:, 1, 0] = y * x * C + z * s
    T[:, 1, 1] = c + y * y * C
    T[:, 1, 2] = y * z * C - x * s
    T[:, 2, 0] = z * x * C - y * s
    T[:, 2, 1] = z * y * C + x * s
    T[:, 2, 2] = c + z * z * C
    T[:, 3, 3] = 1.0
    return T


def joint_transforms(robot: RobotModel, joint: int, angles: np.ndarray) -> np.ndarray:
    """``frame_{joint}_T_frame_{joint+1}`` (M, 4, 4) for ``angles`` (M,) [rad] of one joint (0-based)."""
    return robot.joint_origin[joint] @ axis_rotations(robot.joint_axis[joint], angles)


def link_frames(robot: RobotModel, q: object) -> np.ndarray:
    """``base_T_frame`` (N, n + 1, 4, 4) of the base (frame 0) and every joint's child link.

    Args:
        robot: the robot model.
        q: (N, n) or (n,) joint angles [rad].
    """
    Q = as_configurations(q, robot.n_joints)
    N, n = Q.shape
    # All joint rotations at once (N, n, 4, 4), then the chain product.
    c, s = np.cos(Q)[..., None, None], np.sin(Q)[..., None, None]
    A = robot.joint_axis
    outer = A[:, :, None] * A[:, None, :]  # (n, 3, 3)
    skew = np.zeros((n, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -A[:, 2], A[:, 1], -A[:, 0]
    skew -= skew.transpose(0, 2, 1)
    rot = np.zeros((N, n, 4, 4))
    rot[..., :3, :3] = c * np.eye(3) + s * skew + (1.0 - c) * outer
    rot[..., 3, 3] = 1.0
    local = robot.joint_origin @ rot  # (N, n, 4, 4)
    frames = np.empty((N, n + 1, 4, 4))
    frames[:, 0] = np.eye(4)
    frames[:, 1] = local[:, 0]
    for i in range(1, n):
        np.matmul(frames[:, i], local[:, i], out=frames[:, i + 1])
    return frames


def tool_transform(robot: RobotModel, q: object) -> np.ndarray:
    """``base_T_tool`` (N, 4, 4) of the tool centre point."""
    return link_frames(robot, q)[:, -1] @ robot.last_T_tool


def tool_position(robot: RobotModel, q: object) -> np.ndarray:
    """Tool centre point positions (N, 3) [m] in the base frame."""
    return tool_transform(robot, q)[:, :3, 3]


def capsule_segments(robot: RobotModel, q: object, frames: np.ndarray | None = None) -> np.ndarray:
    """End points (N, K, 2, 3) [m] of every collision capsule's axis segment in the base frame.

    Args:
        robot: the robot model (capsule radii are ``robot.capsule_radius``, (K,) [m]).
        q: (N, n) joint angles [rad]; ignored when ``frames`` is given.
        frames: optional precomputed :func:`link_frames` output (N, n + 1, 4, 4).
    """
    F = link_frames(robot, q) if frames is None else frames
    T = F[:, robot.capsule_frame]  # (N, K, 4, 4)
    R, t = T[..., :3, :3], T[..., :3, 3]
    a = np.einsum("nkij,kj->nki", R, robot.capsule_a) + t
    b = np.einsum("nkij,kj->nki", R, robot.capsule_b) + t
    return np.stack([a, b], axis=2)


def _joint_axes_and_origins(robot: RobotModel, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World joint axes (N, n, 3) and points on them (N, n, 3) from :func:`link_frames` output."""
    Tj = F[:, :-1] @ robot.joint_origin  # (N, n, 4, 4): joint i's frame before its rotation
    z = np.einsum("nkij,kj->nki", Tj[..., :3, :3], robot.joint_axis)
    return z, Tj[..., :3, 3]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def jacobian(robot: RobotModel, q: object) -> np.ndarray:
    """Geometric Jacobian of the tool-point position, (N, 3, n) [m/rad].

    Column i is ``z_i x (p_tool - o_i)``: the tool point's velocity per unit speed of joint i.
    """
    F = link_frames(robot, q)
    p = (F[:, -1] @ robot.last_T_tool)[:, :3, 3]  # (N, 3)
    z, o = _joint_axes_and_origins(robot, F)
    return _cross(z, p[:, None, :] - o).transpose(0, 2, 1)


def flange_jacobian(robot: RobotModel, q: object) -> np.ndarray:
    """Full 6 x n geometric Jacobian (N, 6, n) at the flange: linear rows [m/rad] on top of angular rows."""
    F = link_frames(robot, q)
    p = (F[:, -1] @ robot.last_T_flange)[:, :3, 3]
    z, o = _joint_axes_and_origins(robot, F)
    return np.concatenate([_cross(z, p[:, None, :] - o), z], axis=2).transpose(0, 2, 1)


def wrap_to_pi(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(angles) + np.pi) % (2.0 * np.pi) - np.pi
