"""The approach speed v_h of an obstacle towards the robot (ISO/TS 15066's person speed).

``v_h`` is the rate at which the gap between the obstacle and the nearest robot capsule
shrinks: the obstacle velocity's component along the direction of their closest pair (the
derivative of the distance between two convex sets when one translates), 0 for an obstacle
moving away. The closest pair is found to a known tolerance and the direction error it allows
is added, so ``v_h`` is never below the true rate. Base frame, metres, seconds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.errors import InvalidInput
from planner.obstacles import Obstacle

from .cores import obstacle_cores
from .protective import ISO_13855_HUMAN_SPEED_MPS

# Fractions along each capsule axis at which robot points are taken for the approach direction.
_AXIS_SAMPLES = np.linspace(0.0, 1.0, 9)
# Offsets (in sample spacings) tried around the best sample of the nearest capsule's axis.
_BRACKET = np.linspace(-1.0, 1.0, 65)


def _approach_speeds(
    obstacles: Sequence[Obstacle],
    points: np.ndarray,
    offsets: np.ndarray | float,
    segments: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Approach speed (M,) [m/s] of each obstacle towards the nearest of ``points`` (P, 3) [m].

    Works in each obstacle's frame: the closest point of the obstacle's core (centre, axis
    segment, solid box or solid cylinder) to every robot point, the nearest robot point by
    distance minus ``offsets`` (P,) [m] (the capsule radii, so the nearest robot *surface*
    decides), and the velocity's component along the unit vector u from the obstacle to it.
    A robot point inside the obstacle gets the full speed.

    With ``segments = (a (C, 3), b (C, 3), owner (P,))`` the points are the ``_AXIS_SAMPLES``
    of C robot segments (point ``s C + c`` lies at ``_AXIS_SAMPLES[s]`` along segment
    ``owner[s C + c] = c``), and the speed bounds the rate at which the gap between the
    obstacle's core and the nearest *segment* shrinks, ``u* . v`` with u* the direction of
    their closest pair (the derivative of the distance of two convex sets under translation):

    - f(t), the distance from ``a + t (b - a)`` to the convex core, is convex in t, so a
      minimiser t* lies within one sample spacing of the best sample; one pass over
      ``_BRACKET`` around it leaves ``|t - t*| <= 1/256``: the point p is within
      ``e = |b - a| / 256`` of a closest point p*.
    - Projection onto a convex set is 1-Lipschitz, so the gap vector ``g = p - y(p)`` is
      within ``2e`` of the true one ``g*``, and ``|g/|g| - g*/|g*|| <= 2 |g - g*| / |g|``:
      ``u* . v <= u . v + 4 e |v| / |g|``. That is what is returned (at most ``|v|``): never
      below the true rate, and above it by at most ``8 e |v| / |g|``.
    """
    M = len(obstacles)
    cores = obstacle_cores(obstacles)
    Rt, centre = cores.obstacle_R_base, cores.centre
    vel, shell = cores.velocity, cores.shell_radius
    local = Rt @ (points.T[None] - centre)  # (M, 3, P) in each obstacle's frame
    diff = cores.gap(local)
    core = np.sqrt(np.einsum("mip,mip->mp", diff, diff))  # (M, P) distance to the core
    k = np.argmin(core - offsets, axis=1)
    rows = np.arange(M)
    if segments is None:
        g, dist, err = diff[rows, :, k], core[rows, k], 0.0
    else:
        seg_a, seg_b, owner = segments
        c = owner[k]
        a = Rt @ (seg_a[c, :, None] - centre)  # (M, 3, 1) the segment in each obstacle's frame
        ab = Rt @ (seg_b[c, :, None] - centre) - a
        spacing = _AXIS_SAMPLES[1] - _AXIS_SAMPLES[0]
        ts = _AXIS_SAMPLES[k // seg_a.shape[0], None] + spacing * _BRACKET  # (M, G)
        ts = np.minimum(np.maximum(ts, 0.0), 1.0)
        d = cores.gap(a + ab * ts[:, None])  # (M, 3, G)
        f2 = np.einsum("mig,mig->mg", d, d)
        j = np.argmin(f2, axis=1)
        g, dist = d[rows, :, j], np.sqrt(f2[rows, j])
        err = np.sqrt(np.einsum("mik,mik->m", ab, ab)) * (2.0 * spacing / (_BRACKET.size - 1))
    v_local = (Rt @ vel[:, :, None])[:, :, 0]  # (M, 3) velocity in each obstacle's frame
    speed = np.sqrt(np.einsum("mi,mi->m", vel, vel))
    inside = dist <= shell + 1e-12  # the robot reaches into the obstacle: no direction
    toward = (np.einsum("mi,mi->m", g, v_local) + 4.0 * err * speed) / np.where(inside, 1.0, dist)
    return np.where(inside, speed, np.minimum(np.maximum(toward, 0.0), speed))


def approach_speed(
    obstacle: Obstacle,
    robot_points: object,
    *,
    velocity_known: bool = True,
    default_speed_mps: float = ISO_13855_HUMAN_SPEED_MPS,
) -> float:
    """Speed [m/s] at which ``obstacle`` approaches the nearest of ``robot_points``.

    The component of the obstacle's velocity along the unit vector from its closest surface
    point to the nearest robot point: the rate at which that separation shrinks (the
    directional derivative of the distance field along the velocity). An obstacle moving
    away, or sideways, has approach speed 0; a robot point inside the obstacle gets the full
    speed ``|v|``.

    Args:
        obstacle: the obstacle, velocity in [m/s] in the base frame.
        robot_points: (P, 3) [m] points of the robot in the base frame.
        velocity_known: False when the obstacle's velocity is not measured (e.g. the first
            frame of a track): the ISO 13855 walking speed is returned instead.
        default_speed_mps: that speed [m/s].

    Returns:
        The approach speed, >= 0 [m/s].
    """
    if not velocity_known:
        return float(default_speed_mps)
    P = np.asarray(robot_points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] == 0:
        raise InvalidInput(f"robot_points must have shape (P, 3) with P >= 1, got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InvalidInput("robot_points must be finite (no NaN or inf)")
    return float(_approach_speeds([obstacle], P, 0.0)[0])
