"""The collision-free database candidates for a target, in RMSE order from a configuration.

What the fallback planner takes as its goal configurations: the database's candidates for the
target, every joint moved to the 2 pi-equivalent angle nearest the current one within the
limits (theta6 kept), ranked by RMSE (ties by database index, as in Algorithm 1), and kept
when they are free: layer (a) of :mod:`planner.collision` drops the ones it proves
colliding, FCL (obstacles, self-collision, mounting plane) decides the rest.

Units: [rad], [m]; positions in the robot base frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from planner.collision import COLLIDING, FclChecker, ObstacleSet, check_safety, classify
from planner.errors import InvalidInput
from planner.obstacles import Obstacle
from planner.omrm.ranking import _adjust_rows, _next_batch, _rmse_kernel

from .common import _as_joint_vector, _as_target, default_checker
from .options import CandidateSource

BATCH = 64  # ranks taken from the ranking at a time


@dataclass(frozen=True, eq=False)
class FreeCandidates:
    """The collision-free candidates of :func:`free_candidates`.

    Attributes:
        q: (G, n) [rad] read-only, the free candidates in ranking order (RMSE from the
            current configuration, then database index), moved near it; G = 0 when none is
            free or the target is out of the database's reach.
        candidates: C, the database's candidates for the target, free or not.
        reason: the database's reason when C == 0 (the target is out of reach), else None.
    """

    q: np.ndarray
    candidates: int
    reason: str | None = None

    def __len__(self) -> int:
        """G, the number of free candidates found."""
        return int(self.q.shape[0])


def free_candidates(
    db: CandidateSource,
    q_current: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    *,
    safety_distance: float = 0.02,
    limit: int | None = None,
    checker: FclChecker | None = None,
) -> FreeCandidates:
    """The first ``limit`` (default: all) free database candidates for ``target`` by RMSE from ``q_current``.

    Args:
        db: the configuration database (``db.robot``, ``db.query``).
        q_current: (n,) [rad] the configuration the RMSE is measured from.
        target: (3,) [m] the tool position, base frame.
        obstacles: an :class:`ObstacleSet`, or Obstacles (validated and packed here).
        safety_distance: d_s [m] >= 0; a capsule closer than this to an obstacle collides.
        limit: stop after this many free candidates (an integer >= 1), or None for all.
        checker: FCL scratch to reuse (a per-thread one by default).

    Raises:
        InvalidInput: bad q_current, target, safety distance or limit. InvalidObstacle: a bad obstacle.
    """
    robot = db.robot
    q_cur = _as_joint_vector(q_current, robot.n_joints)
    x = _as_target(target)
    d_s = check_safety(safety_distance)
    if limit is not None and (not isinstance(limit, int) or limit < 1):
        raise InvalidInput(f"limit must be None or an integer >= 1, got {limit!r}")
    ob = ObstacleSet.from_obstacles(obstacles)
    ch = checker if checker is not None else default_checker(robot)
    cands = db.query(x)
    if len(cands) == 0:
        return FreeCandidates(_read_only(np.empty((0, robot.n_joints))), 0, cands.reason)
    cq = np.ascontiguousarray(cands.q, dtype=np.float64)
    rmse = _rmse_kernel(cq, q_cur, robot.lower, robot.upper)
    found: list[np.ndarray] = []
    prev_key, prev_idx = -math.inf, -1
    while limit is None or len(found) < limit:
        batch = _next_batch(rmse, prev_key, prev_idx, BATCH)
        if batch.size == 0:
            break
        prev_key, prev_idx = float(rmse[batch[-1]]), int(batch[-1])
        Q = _adjust_rows(cq, batch, q_cur, robot.lower, robot.upper)
        for j in np.flatnonzero(classify(robot, Q, ob, d_s) != COLLIDING):
            if ch.is_free(Q[j], ob, d_s):
                found.append(Q[j])
                if len(found) == limit:
                    break
    q = np.stack(found) if found else np.empty((0, robot.n_joints))
    return FreeCandidates(_read_only(q), len(cands))


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
