"""One configuration's capsule axis end points and their velocities under joint velocities.

The frames are the product of the joint transforms of :func:`planner.kinematics.chain.link_frames`
for a single configuration, with each rotation written as Rodrigues' pieces
``cos q * (I - a a^T) + sin q * [a]_x + a a^T`` (so a rotation entry on the axis is exactly 1);
the point velocities come from prefix sums of the joint twists. tests/test_kinematics.py checks
the end points against :func:`planner.kinematics.chain.capsule_segments` and the velocities
against the capsule points' Jacobians. Base frame, metres, radians, seconds.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput
from planner.robot import RobotModel


def _skew_basis() -> np.ndarray:
    """(3, 9): ``(w @ basis).reshape(3, 3)`` is the cross-product matrix [w]_x."""
    basis = np.zeros((3, 3, 3))
    for i in range(3):
        e = np.eye(3)[i]
        basis[i] = [[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]]
    return basis.reshape(3, 9)


_SKEW = _skew_basis()


@dataclass(frozen=True, eq=False)
class _Chain:
    """Per-robot constants of the single-configuration kinematics.

    Joint j's local transform at angle q is ``origin_j @ (cos q * A + sin q * B + C)`` with the
    4x4 pieces of Rodrigues' formula ``A = I - a a^T``, ``B = [a]_x``, ``C = a a^T + e_33``.
    """

    origin: np.ndarray  # (n, 4, 4) frame_j_T_joint_j at zero angle
    rod_cos: np.ndarray  # (n, 4, 4)
    rod_sin: np.ndarray  # (n, 4, 4)
    rod_const: np.ndarray  # (n, 4, 4)
    axis: np.ndarray  # (n, 3, 1) in the joint frame
    cap_frame: np.ndarray  # (K,) chain frame of each capsule
    cap_frame2: np.ndarray  # (2K,) the same for starts, then ends
    cap_ab: np.ndarray  # (2K, 4, 1) homogeneous segment starts, then ends, in their frames
    cap_radius: np.ndarray  # (K,) [m]


@functools.lru_cache(maxsize=8)
def _chain_constants(robot: RobotModel) -> _Chain:
    """The :class:`_Chain` of ``robot`` (cached per model)."""
    A = np.asarray(robot.joint_axis, dtype=float)
    n = A.shape[0]
    rod_cos, rod_sin, rod_const = np.zeros((3, n, 4, 4))
    outer = A[:, :, None] * A[:, None, :]
    rod_cos[:, :3, :3] = np.eye(3) - outer
    rod_sin[:, :3, :3] = (A @ _SKEW).reshape(n, 3, 3)
    rod_const[:, :3, :3] = outer
    rod_const[:, 3, 3] = 1.0
    frame = np.asarray(robot.capsule_frame, dtype=np.int64)
    ab = np.concatenate([robot.capsule_a, robot.capsule_b])
    return _Chain(
        origin=np.ascontiguousarray(robot.joint_origin, dtype=float),
        rod_cos=rod_cos,
        rod_sin=rod_sin,
        rod_const=rod_const,
        axis=A[:, :, None],
        cap_frame=frame,
        cap_frame2=np.concatenate([frame, frame]),
        cap_ab=np.concatenate([ab, np.ones((ab.shape[0], 1))], axis=1)[:, :, None],
        cap_radius=np.asarray(robot.capsule_radius, dtype=float),
    )


def _vector(name: str, value: object, n: int) -> np.ndarray:
    """``value`` as a finite float (n,) array.

    Raises:
        InvalidInput: wrong shape or non-finite values; the message names ``name``.
    """
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise InvalidInput(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (no NaN or inf)")
    return arr


def capsule_motion(robot: RobotModel, q: object, dq: object) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule axis end points, their velocities, and a bound on every capsule point's speed.

    Velocities: joint j turns at dq_j about the world axis z_j through the point o_j, so a
    point p carried by frame f moves at ``v(p) = sum_{j<f} dq_j z_j x (p - o_j)
    = W_f x p - U_f`` with the prefix sums ``W_f = sum_{j<f} dq_j z_j`` (the frame's angular
    velocity) and ``U_f = sum_{j<f} (dq_j z_j) x o_j``.

    The speed bound: a rigid link's point velocity ``v(p) = v(a) + w x (p - a)`` is affine in
    ``p``, so along a capsule axis its norm is largest at an end point, and a surface point is
    at most ``r`` from the axis and adds at most ``|w| r``; the bound is
    ``max_k max(|v(a_k)|, |v(b_k)|) + |w_k| r_k``.

    Args:
        robot: the robot model.
        q: (n,) joint angles [rad].
        dq: (n,) joint velocities [rad/s].

    Returns:
        End points (2K, 3) [m] (the K starts, then the K ends), their velocities (2K, 3)
        [m/s], and the speed bound [m/s].

    Raises:
        InvalidInput: ``q`` or ``dq`` not a finite (n,) vector.
    """
    c = _chain_constants(robot)
    n = c.axis.shape[0]
    Q, dQ = _vector("q", q, n), _vector("dq", dq, n)
    cos, sin = np.cos(Q)[:, None, None], np.sin(Q)[:, None, None]
    local = c.origin @ (cos * c.rod_cos + sin * c.rod_sin + c.rod_const)  # (n, 4, 4)
    F = np.empty((n + 1, 4, 4))  # base_T_frame
    F[0] = np.eye(4)
    F[1] = local[0]
    for j in range(1, n):
        np.matmul(F[j], local[j], out=F[j + 1])
    # Joint j's rotation leaves its own axis fixed: z_j = R_{j+1} axis_j, o_j = t_{j+1}.
    w = (F[1:, :3, :3] @ c.axis)[:, :, 0] * dQ[:, None]  # (n, 3) dq_j z_j [rad/s]
    o = F[1:, :3, 3:]  # (n, 3, 1)
    W = np.zeros((n + 1, 3))
    U = np.zeros((n + 1, 3))
    np.cumsum(w, axis=0, out=W[1:])
    np.cumsum(((w @ _SKEW).reshape(n, 3, 3) @ o)[:, :, 0], axis=0, out=U[1:])
    f2 = c.cap_frame2
    P = (F[f2] @ c.cap_ab)[:, :3, 0]  # (2K, 3)
    V = ((W @ _SKEW).reshape(n + 1, 3, 3)[f2] @ P[:, :, None])[:, :, 0] - U[f2]  # (2K, 3) [m/s]
    K = c.cap_radius.size
    end_speed = np.sqrt(np.einsum("ij,ij->i", V, V)).reshape(2, K).max(axis=0)
    omega = np.sqrt(np.einsum("ij,ij->i", W, W))[c.cap_frame]
    return P, V, float(np.max(end_speed + omega * c.cap_radius))
