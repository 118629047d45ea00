"""Layer (a), the batched conservative check: clearances and verdicts of configurations.

For N configurations (or their capsule segments (N, K, 2, 3) [m]) at once: conservative
clearances (:func:`min_clearance`), verdicts FREE / COLLIDING / AMBIGUOUS
(:func:`classify`, :func:`classify_segments`, :func:`classify_config`), the pairs left to
FCL (:func:`pairs_open`) and the exact self and plane checks. Never a false FREE.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from planner.errors import InvalidInput
from planner.kinematics.capsules import robot_arrays, segments
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .bounds import (
    COLLIDING,
    FREE,
    HIT_MARGIN_M,
    TOL_M,
    _classify_config_kernel,
    _classify_kernel,
    _min_clearance_kernel,
    _self_kernel,
    _state_kernel,
)
from .obstacle_set import ObstacleSet, check_safety


def _as_segments(robot: RobotModel, segs: np.ndarray) -> np.ndarray:
    S = np.ascontiguousarray(segs, dtype=np.float64)
    if S.ndim == 3:
        S = S[None]
    if S.ndim != 4 or S.shape[1:] != (robot.n_capsules, 2, 3):
        raise InvalidInput(f"segments must have shape (N, {robot.n_capsules}, 2, 3); got {S.shape}")
    return S


def min_clearance(robot: RobotModel, segs: np.ndarray, obstacle_set: ObstacleSet) -> np.ndarray:
    """Conservative clearance (N,) [m]: a lower bound on the distance between the robot's capsules
    (radii subtracted) and the obstacles; negative when they may overlap, +inf without obstacles.

    Args:
        robot: the robot model (capsule radii).
        segs: (N, K, 2, 3) [m] capsule segments, e.g. from :func:`segments`.
        obstacle_set: packed obstacles.
    """
    S = _as_segments(robot, segs)
    ob = ObstacleSet.from_obstacles(obstacle_set)
    out = np.empty(S.shape[0])
    ra = robot_arrays(robot)
    _min_clearance_kernel(
        S, ra.radius, ob.kind, ob.center, ob.rotation, ob.half, ob.radius, ob.bound, ob.seg_a, ob.seg_b, out
    )
    return out


def classify_segments(
    robot: RobotModel, segs: np.ndarray, obstacle_set: ObstacleSet, safety: float, *, pairs: bool = False
) -> Any:
    """Layer (a) verdicts (N,) int8 (FREE, COLLIDING or AMBIGUOUS) for capsule segments (N, K, 2, 3).

    With ``pairs=True`` also returns an (N, K, M) bool array marking, for configurations that
    are not COLLIDING, the capsule-obstacle pairs layer (a) could not prove free (FCL needs to
    look only at those).
    """
    S = _as_segments(robot, segs)
    ob = ObstacleSet.from_obstacles(obstacle_set)
    ra = robot_arrays(robot)
    out = np.empty(S.shape[0], dtype=np.int8)
    undecided = np.zeros((S.shape[0], S.shape[1], len(ob)), dtype=np.bool_)
    _classify_kernel(
        S,
        ra.radius,
        ra.plane_checked,
        float(robot.mounting_plane_z),
        ra.self_pairs,
        ob.packed,
        check_safety(safety),
        TOL_M,
        HIT_MARGIN_M,
        out,
        undecided,
    )
    return (out, undecided) if pairs else out


def pairs_open(robot: RobotModel, q: object, obstacle_set: ObstacleSet, safety: float) -> np.ndarray:
    """(K, M) bool: the capsule-obstacle pairs of one configuration that layer (a) cannot prove
    free (all True when it proves a collision); FCL needs to look only at these."""
    status, undecided = classify_segments(robot, segments(robot, q), obstacle_set, safety, pairs=True)
    return np.ones_like(undecided[0]) if status[0] == COLLIDING else undecided[0]


def classify(
    robot: RobotModel, q: object, obstacle_set: ObstacleSet | Iterable[Obstacle], safety: float
) -> np.ndarray:
    """Layer (a) verdicts (N,) int8 for configurations ``q`` (N, 6) [rad]; see the module docstring."""
    return classify_segments(robot, segments(robot, q), ObstacleSet.from_obstacles(obstacle_set), safety)


def conservative_free(
    robot: RobotModel, q: object, obstacle_set: ObstacleSet | Iterable[Obstacle], safety: float
) -> np.ndarray:
    """(N,) bool: True only where layer (a) proves the configuration free (never a false True).

    Args:
        robot: the robot model.
        q: (N, 6) [rad] configurations.
        obstacle_set: packed obstacles (an iterable of Obstacle is packed here).
        safety: safety distance d_s >= 0 [m].
    """
    return classify(robot, q, ObstacleSet.from_obstacles(obstacle_set), safety) == FREE


def self_collision(robot: RobotModel, q: object, segs: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: two capsules of ``robot.self_pairs`` overlap (exact capsule-capsule distance).

    ``segs`` (N, K, 2, 3): precomputed :func:`segments` of ``q`` (q is then ignored).
    """
    S = segments(robot, q) if segs is None else _as_segments(robot, segs)
    ra = robot_arrays(robot)
    out = np.empty(S.shape[0], dtype=np.bool_)
    _self_kernel(S, ra.radius, ra.self_pairs, out)
    return out


def plane_collision(robot: RobotModel, q: object, segs: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: a capsule of ``robot.plane_checked`` reaches below ``robot.mounting_plane_z``."""
    S = segments(robot, q) if segs is None else _as_segments(robot, segs)
    zmin = S[..., 2].min(axis=2) - robot.capsule_radius  # (N, K)
    return np.any((zmin < robot.mounting_plane_z) & robot.plane_checked, axis=1)


def clearance_state(
    robot: RobotModel, q: np.ndarray, ob: ObstacleSet, safety: float
) -> tuple[int, bool, float]:
    """(layer (a) verdict, self or plane collision, conservative clearance [m]) of one configuration.

    One compiled call for a validated (6,) float64 ``q`` [rad]: the verdict of
    :func:`classify`, :func:`self_collision` or :func:`plane_collision`, and
    :func:`min_clearance`.
    """
    ra = robot_arrays(robot)
    status, touching, clear = _state_kernel(
        ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, q, ra.radius, ra.plane_checked,
        float(robot.mounting_plane_z), ra.self_pairs, ob.packed, float(safety), TOL_M, HIT_MARGIN_M,
    )  # fmt: skip
    return int(status), bool(touching), float(clear)


def classify_config(
    robot: RobotModel, q: np.ndarray, ob: ObstacleSet, safety: float
) -> tuple[int, np.ndarray]:
    """Layer (a) verdict of one validated (6,) float64 configuration and its open pairs (K, M).

    One compiled call: the same verdict as :func:`classify`, and for a configuration that
    is not COLLIDING the capsule-obstacle pairs layer (a) could not prove free.
    """
    ra = robot_arrays(robot)
    undecided = np.zeros((1, robot.n_capsules, len(ob)), dtype=np.bool_)
    status = _classify_config_kernel(
        ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, q, ra.radius, ra.plane_checked,
        float(robot.mounting_plane_z), ra.self_pairs, ob.packed, float(safety), TOL_M, HIT_MARGIN_M, undecided,
    )  # fmt: skip
    return int(status), undecided[0]
