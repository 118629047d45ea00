"""The robot's speed towards an obstacle: ISO/TS 15066's directed speed v_r, and its omnidirectional bound.

:func:`directed_speeds` bounds, per obstacle, ``max(0, v(p) . u(p))`` over *every* point p of
every capsule axis (u: the unit vector from p to the obstacle's closest point), with a proven
bound for the points between the ones evaluated. It never exceeds :func:`robot_speed`, the
bound on every capsule point's speed, which is used instead where the obstacle is within
``min_gap_m`` of a capsule. Base frame, metres, radians, seconds.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from planner.kinematics.motion import capsule_motion
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .cores import obstacle_cores


def robot_speed(robot: RobotModel, q: object, dq: object) -> float:
    """Upper bound [m/s] on the speed of every point of the robot's capsule model.

    A rigid link's point velocity ``v(p) = v(a) + w x (p - a)`` is affine in ``p``, so along a
    capsule axis its norm is largest at an end point; a surface point is at most ``r`` from
    the axis and adds at most ``|w| r``. The bound is therefore
    ``max_k max(|v(a_k)|, |v(b_k)|) + |w_k| r_k``, with the exact end point velocities of
    :func:`planner.kinematics.motion.capsule_motion`.

    Args:
        robot: the robot model.
        q: (6,) joint angles [rad].
        dq: (6,) joint velocities [rad/s].
    """
    return capsule_motion(robot, q, dq)[2]


_DIRECTED_PIECES = 32
"""Each capsule axis is cut into this many pieces for :func:`directed_speeds`."""
# Fractions along each axis: the piece ends (even indices) and the midpoints between them.
_DIRECTED_FINE = np.linspace(0.0, 1.0, 2 * _DIRECTED_PIECES + 1)


def _directed_speeds(
    obstacles: Sequence[Obstacle],
    ends: np.ndarray,
    vels: np.ndarray,
    radii: np.ndarray,
    omni: float,
    min_gap_m: float,
) -> np.ndarray:
    """(M,) upper bounds [m/s] on the robot's directed speed towards each obstacle.

    ``ends`` (2K, 3) [m] and ``vels`` (2K, 3) [m/s] are the capsule axis end points and their
    velocities (starts, then ends), ``radii`` (K,) [m] the capsule radii, ``omni`` the
    omnidirectional bound (:func:`robot_speed`). The argument is :func:`directed_speeds`'.
    """
    M, K = len(obstacles), radii.size
    if omni == 0.0:  # at rest
        return np.zeros(M)
    cores = obstacle_cores(obstacles)
    Rt, centre, shell = cores.obstacle_R_base, cores.centre, cores.shell_radius
    a, b, va, vb = ends[:K], ends[K:], vels[:K], vels[K:]
    s = _DIRECTED_FINE[:, None, None]  # (F, 1, 1)
    F = s.shape[0]
    # The velocity field of a rigid link is affine along its axis: exact at every fraction.
    v = (1.0 - s) * va + s * vb  # (F, K, 3) [m/s] in the base frame
    x = ((1.0 - s) * a + s * b)[::2]  # (N+1, K, 3) the piece ends
    n = x.shape[0]
    local = Rt @ (x.reshape(-1, 3).T[None] - centre)  # (M, 3, (N+1) K)
    g = cores.gap(local)  # from the core's closest point to each x
    delta = np.sqrt(np.einsum("mip,mip->mp", g, g)).reshape(M, n, K)  # core distance [m]
    u = -g.reshape(M, 3, n, K) / np.maximum(delta, 1e-300)[:, None]  # towards the core, obstacle frame
    v_local = (Rt @ v.reshape(-1, 3).T[None]).reshape(M, 3, F, K)
    speed = np.sqrt(np.einsum("fki,fki->fk", v, v))  # (F, K)
    # Piece end j covers the axis within half a piece of it: the fine points 2j - 1 .. 2j + 1.
    j = np.arange(n)
    around = [np.maximum(2 * j - 1, 0), 2 * j, np.minimum(2 * j + 1, F - 1)]
    dot = np.max([np.einsum("minK,minK->mnK", v_local[:, :, i], u) for i in around], axis=0)
    top = np.max([speed[i] for i in around], axis=0)[None]  # (1, N+1, K) largest |v| there
    reach = np.linalg.norm(b - a, axis=1) / (2 * _DIRECTED_PIECES)  # (K,) half a piece [m]
    rho = delta - reach  # lower bound on the core distance within half a piece
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(rho > 0.0, dot + top * reach / rho, np.inf)
    bound = np.minimum(bound, top)  # |v . u| <= |v| in any case
    v_dir = bound.reshape(M, -1).max(axis=1)
    # A person within min_gap_m of a capsule (or touching it): no direction to rely on.
    gap = (rho - shell[:, None, None] - radii).reshape(M, -1).min(axis=1)
    v_dir = np.where(gap < min_gap_m, omni, np.minimum(v_dir, omni))
    return np.maximum(v_dir, 0.0)


def directed_speeds(
    robot: RobotModel, q: object, dq: object, obstacles: Iterable[Obstacle], *, min_gap_m: float = 0.0
) -> np.ndarray:
    """Upper bounds [m/s] on the robot's directed speed towards each obstacle (ISO/TS 15066 v_r).

    For an obstacle with convex shape O, the bound is at least
    ``sup_p max(0, v(p) . u(p))`` over every point p of every capsule axis, with ``v(p)`` the
    point's velocity and ``u(p)`` the unit vector from p to its closest point of O. That sup
    bounds the rate at which the distance between any capsule and O can shrink through the
    robot's own motion (the distance from a capsule's surface is its axis distance minus the
    radius, with the same derivative, and the derivative of a minimum distance is that of one
    of its closest points). Between the 33 points taken along each axis:

    - the velocity field of a rigid link is affine along its axis, so ``v`` is exact at the
      piece midpoints too and ``v . u_j`` (u fixed) is largest at an end of the half piece a
      point j covers; ``|v|`` is convex along the axis, also largest at those ends;
    - ``u(x) = -(x - pi(x)) / |x - pi(x)|`` with pi the projection onto O's core (the
      obstacle minus its sphere/capsule radius: the same direction). ``x - pi(x)`` is
      1-Lipschitz (the complement of a projection onto a convex set is nonexpansive) and
      ``z / |z|`` is (1/rho)-Lipschitz where ``|z| >= rho`` (``rho z / |z|`` is the
      projection onto the ball of radius rho). The core distance is 1-Lipschitz, so within
      ``e`` (half a piece) of point j it is at least ``rho = delta_j - e``, and there
      ``|u(x) - u_j| <= e / rho``.

    Hence ``v(x) . u(x) <= max(v . u_j at the half piece's ends) + max |v| e / rho`` over the
    half piece, at most ``max |v|`` there. The result is the largest of these over all points
    and capsules, clipped at 0 from below (moving away does not shrink S_p below its constant
    part) and at the omnidirectional :func:`robot_speed` from above; where an obstacle comes
    within ``min_gap_m`` of a capsule (or rho <= 0: no reliable direction) it is that
    omnidirectional bound. Scaling ``dq`` by ``c >= 0`` scales the result by ``c``.

    Args:
        robot: the robot model.
        q: (6,) joint angles [rad].
        dq: (6,) joint velocities [rad/s].
        obstacles: M obstacles (their velocities do not matter here: the person stands still).
        min_gap_m: [m] below this capsule-obstacle gap the omnidirectional bound is used.

    Returns:
        (M,) directed speeds [m/s], each in ``[0, robot_speed(robot, q, dq)]``.
    """
    obs = list(obstacles)
    ends, vels, omni = capsule_motion(robot, q, dq)
    if not obs:
        return np.zeros(0)
    radii = np.asarray(robot.capsule_radius, dtype=float)
    return _directed_speeds(obs, ends, vels, radii, omni, float(min_gap_m))
