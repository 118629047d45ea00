"""Layer (b), the exact checks with python-fcl, and :func:`free_config` (layer (a) first).

:class:`FclChecker` keeps one ``fcl.CollisionObject`` per robot capsule (per-query scratch,
not thread-safe) and moves them to each queried configuration; obstacles keep their FCL
objects in their :class:`~planner.collision.obstacle_set.ObstacleSet`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import fcl
import numpy as np
from numba import njit

from planner.errors import InvalidInput
from planner.kinematics.capsules import _chain, _fast_configurations, robot_arrays
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .bounds import COLLIDING, FREE
from .conservative import classify_config
from .obstacle_set import ObstacleSet, check_safety

_INF = math.inf


@njit(cache=True)
def _capsule_poses_kernel(origins, axes, cap_frame, frame_T_capsule, q, R, t):  # type: ignore[no-untyped-def]
    n = origins.shape[0]
    F = np.empty((n + 1, 4, 4))
    _chain(origins, axes, q, F)
    for k in range(cap_frame.shape[0]):
        f = cap_frame[k]
        for r in range(3):
            for c in range(3):
                s = 0.0
                for j in range(3):
                    s += F[f, r, j] * frame_T_capsule[k, j, c]
                R[k, r, c] = s
            s = F[f, r, 3]
            for j in range(3):
                s += F[f, r, j] * frame_T_capsule[k, j, 3]
            t[k, r] = s


class FclChecker:
    """Exact collision checks with python-fcl for one robot: per-query scratch, not thread-safe.

    The robot's capsules are ``fcl.Capsule`` objects created once; each query moves them to
    the configuration (transforms updated in place) and asks FCL with a fresh
    ``DistanceResult`` per pair. Obstacles come as an :class:`ObstacleSet` (or a list of
    Obstacle, packed on each call) and keep their own FCL objects.
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._ra = robot_arrays(robot)
        self._objects = [
            fcl.CollisionObject(fcl.Capsule(float(r), float(max(L, 1e-9))), fcl.Transform())
            for r, L in zip(self._ra.radius, self._ra.cap_length, strict=True)
        ]
        K = robot.n_capsules
        self._R = np.empty((K, 3, 3))
        self._t = np.empty((K, 3))
        self._request = fcl.DistanceRequest()
        self._crequest = fcl.CollisionRequest()
        self.queries = 0  # number of configurations placed (for cost accounting)

    def _place(self, q: object, which: Iterable[int] | None = None) -> None:
        """Move the capsules (all, or the indices in ``which``) to configuration q (6,)."""
        Q = _fast_configurations(q, self.robot.n_joints)
        if Q.shape[0] != 1:
            raise InvalidInput(f"FclChecker takes one configuration (6,); got {Q.shape}")
        ra = self._ra
        _capsule_poses_kernel(ra.origins, ra.axes, ra.cap_frame, ra.frame_T_capsule, Q[0], self._R, self._t)
        for k in range(len(self._objects)) if which is None else which:
            self._objects[k].setTransform(fcl.Transform(self._R[k], self._t[k]))
        self.queries += 1

    def _pair_distance(self, k: int, other: fcl.CollisionObject) -> float:
        return float(fcl.distance(self._objects[k], other, self._request, fcl.DistanceResult()))

    def pair_distances(
        self, q: object, obstacles: ObstacleSet | Iterable[Obstacle], pairs: np.ndarray | None = None
    ) -> np.ndarray:
        """FCL distances (K, M) [m] between each robot capsule and each obstacle (-1 when overlapping).

        With a (K, M) bool ``pairs`` only the marked pairs are computed; the others are +inf.
        """
        ob = ObstacleSet.from_obstacles(obstacles)
        K = self.robot.n_capsules
        others = ob.fcl_objects
        out = np.full((K, len(others)), _INF)
        rows = range(K) if pairs is None else np.flatnonzero(np.asarray(pairs).any(axis=1))
        self._place(q, None if pairs is None else rows)
        for k in rows:
            for m, other in enumerate(others):
                if pairs is None or pairs[k, m]:
                    out[k, m] = self._pair_distance(int(k), other)
        return out

    def distance(
        self, q: object, obstacles: ObstacleSet | Iterable[Obstacle], pairs: np.ndarray | None = None
    ) -> float:
        """Smallest FCL distance [m] between the robot's capsules and the obstacles (over ``pairs``).

        Negative (FCL's -1) when some capsule overlaps an obstacle; +inf without obstacles.
        """
        d = self.pair_distances(q, obstacles, pairs)
        return float(d.min()) if d.size else _INF

    def self_collision(self, q: object, *, place: bool = True) -> bool:
        """True when two capsules of ``robot.self_pairs`` collide (FCL ``collide``)."""
        if place:
            self._place(q)
        for u, v in self._ra.self_pairs:
            if fcl.collide(self._objects[u], self._objects[v], self._crequest, fcl.CollisionResult()) > 0:
                return True
        return False

    def _below_plane(self) -> bool:
        z = self.robot.mounting_plane_z
        for k in np.flatnonzero(self._ra.plane_checked):
            half = 0.5 * self._ra.cap_length[k] * abs(self._R[k, 2, 2])
            if self._t[k, 2] - half - self._ra.radius[k] < z:
                return True
        return False

    def is_free(
        self,
        q: object,
        obstacles: ObstacleSet | Iterable[Obstacle],
        safety: float,
        *,
        self_check: bool = True,
        pairs: np.ndarray | None = None,
    ) -> bool:
        """Exact verdict for one configuration (6,) [rad] with safety distance ``safety`` [m].

        Free = every capsule-obstacle FCL distance >= ``safety``, and (with ``self_check``) no
        self-collision and every plane-checked capsule above the mounting plane.

        Args:
            pairs: optional (K, M) bool; FCL is asked only about the marked capsule-obstacle
                pairs, the others being known free (layer (a) proved lb >= d_s, and FCL's GJK
                distance is never below the true one).
        """
        d_s = check_safety(safety)
        ob = ObstacleSet.from_obstacles(obstacles)
        K = self.robot.n_capsules
        if pairs is not None:
            pairs = np.asarray(pairs, dtype=bool)
            if pairs.shape != (K, len(ob)):
                raise InvalidInput(f"pairs must have shape ({K}, {len(ob)}); got {pairs.shape}")
        if self_check or pairs is None:
            self._place(q)
        else:
            self._place(q, np.flatnonzero(pairs.any(axis=1)))
        if self_check and (self._below_plane() or self.self_collision(q, place=False)):
            return False
        for m, other in enumerate(ob.fcl_objects):
            for k in range(K):
                if (pairs is None or pairs[k, m]) and self._pair_distance(k, other) < d_s:
                    return False
        return True


def free_config(
    robot: RobotModel,
    q: object,
    obstacles: ObstacleSet | Iterable[Obstacle],
    safety: float,
    checker: FclChecker,
    *,
    all_pairs: bool = False,
) -> bool:
    """:meth:`FclChecker.is_free` with layer (a) first: the same verdicts, FCL only where needed.

    Layer (a) decides self and plane collisions exactly and proves most obstacle pairs free or
    colliding; FCL is asked only about the capsule-obstacle pairs it leaves open (all pairs
    with ``all_pairs``), and not at all for a configuration it proves free or colliding.
    Agrees with ``checker.is_free`` because FCL's distance is never below the true one
    (a FREE pair has a lower bound >= d_s + 10 um) and its GJK overestimate for boxes and
    cylinders stays below the 2 mm COLLIDING margin (tests/test_collision.py).

    Args:
        q: (6,) [rad]; obstacles: preferably an ObstacleSet packed once per tick.
    """
    Q = _fast_configurations(q, robot.n_joints)
    if Q.shape[0] != 1:
        raise InvalidInput(f"free_config takes one configuration ({robot.n_joints},); got {Q.shape}")
    ob = ObstacleSet.from_obstacles(obstacles)
    d_s = check_safety(safety)
    status, undecided = classify_config(robot, Q[0], ob, d_s)
    if status == COLLIDING:
        return False
    if status == FREE and not all_pairs:
        return True
    return checker.is_free(Q[0], ob, d_s, self_check=False, pairs=None if all_pairs else undecided)
