"""Reconfiguring towards a waypoint ahead (adaptive mode of :mod:`planner.hybrid`).

A reconfiguration is a straight joint motion at the joint-speed limit, and the tool point
covers little of the A* path meanwhile. The executor may instead ask OMRM for a
configuration at a waypoint a few steps ahead, so the tool advances along the path during
the joint motion and one reconfiguration serves every waypoint it skips. This module holds the geometry of that choice; the planner makes the
OMRM queries and checks every motion as it checks any other (OMRM's transition check, then
the executor's per-tick checks and speed limit).

A motion to a waypoint ahead is accepted only when its tool point stays inside the A*
corridor (within ``ee_clearance`` of the path it replaces: the grid was inflated by
``ee_clearance + d_s``, so the tool keeps clear of what A* kept it clear of) and when it is
expected to reach the goal sooner than the reconfiguration at the current waypoint
(:func:`choose`).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise

import numpy as np

from planner import kinematics as K
from planner.robot import RobotModel


def motion_time(
    robot: RobotModel,
    q0: np.ndarray,
    q1: np.ndarray,
    max_joint_speed: float,
    max_tool_speed: float,
    samples: int = 16,
) -> float:
    """Time [s] the executor takes for the straight joint motion ``q0`` (6,) -> ``q1`` (6,) [rad].

    The executor bounds every joint's speed by ``max_joint_speed`` [rad/s] and the tool
    point's first-order speed ``|J(q) dq|`` by ``max_tool_speed`` [m/s]; along ``q(s) = q0 +
    s (q1 - q0)`` that gives ``ds/dt <= min(w / max|dq|, v / |J(q(s)) dq|)``, integrated over
    ``samples`` midpoints of s in [0, 1].
    """
    dq = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
    joint = float(np.max(np.abs(dq))) / max_joint_speed
    if joint == 0.0:
        return 0.0
    s = (np.arange(samples) + 0.5) / samples
    Q = np.asarray(q0, dtype=float)[None, :] + s[:, None] * dq[None, :]  # (samples, 6)
    tool = np.linalg.norm(K.jacobian(robot, Q) @ dq, axis=1) / max_tool_speed  # (samples,) [s]
    return float(np.mean(np.maximum(joint, tool)))


def path_length(start: np.ndarray, waypoints: np.ndarray) -> float:
    """Length [m] of the polyline from ``start`` (3,) through ``waypoints`` (W, 3) [m]."""
    pts = np.vstack([np.asarray(start, dtype=float)[None, :], np.asarray(waypoints, dtype=float)])
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def index_within(start: np.ndarray, waypoints: np.ndarray, waypoint_index: int, reach_m: float) -> int:
    """The furthest index j >= ``waypoint_index`` of ``waypoints`` (W, 3) [m] whose path from
    ``start`` (3,) through ``waypoints[waypoint_index..j]`` is at most ``reach_m`` [m] long
    (``waypoint_index`` itself at least)."""
    pts = np.vstack([np.asarray(start, dtype=float)[None, :], waypoints[waypoint_index:]])
    along = np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))  # (W - waypoint_index,)
    return waypoint_index + max(int(np.searchsorted(along, reach_m, side="right")) - 1, 0)


def corridor_deviation(
    robot: RobotModel, q0: np.ndarray, q1: np.ndarray, polyline: np.ndarray, samples: int = 16
) -> float:
    """Largest distance [m] of the tool point, on ``samples + 1`` evenly spread configurations
    of the straight joint motion ``q0`` -> ``q1`` (6,) [rad], from the ``polyline`` (P, 3) [m]."""
    s = np.linspace(0.0, 1.0, samples + 1)
    q0 = np.asarray(q0, dtype=float)
    Q = q0[None, :] + s[:, None] * (np.asarray(q1, dtype=float) - q0)[None, :]
    p = K.tool_position(robot, Q)  # (S, 3)
    a, b = polyline[:-1], polyline[1:]  # (P - 1, 3) segments
    if len(a) == 0:
        return float(np.max(np.linalg.norm(p - polyline[0], axis=1)))
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    u = np.clip(np.einsum("sij,ij->si", p[:, None, :] - a[None], ab) / L2, 0.0, 1.0)  # (S, P - 1)
    nearest = a[None] + u[..., None] * ab[None]
    return float(np.max(np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1)))


def choose(
    robot: RobotModel,
    q: np.ndarray,
    tool: np.ndarray,
    waypoints: np.ndarray,
    waypoint_index: int,
    path_k: np.ndarray,
    *,
    pick: Callable[[int], np.ndarray | None],
    free_run: Callable[[np.ndarray, int, int], int],
    max_joint_speed: float,
    max_tool_speed: float,
    corridor_m: float,
    queries: int,
    horizon: int,
) -> int:
    """The waypoint index j >= ``waypoint_index`` (k) to reconfigure at, from ``q`` (6,) [rad]
    with the tool at ``tool`` (3,) [m], given OMRM's transition ``path_k`` (L, 6) [rad] (its
    answer last, a via configuration before it) for waypoint k of ``waypoints`` (W, 3) [m].

    Each pick's score is its expected time to the goal less the part all choices share: the
    joint motion's time (:func:`motion_time`), minus the path from the tool to x_j at full tool
    speed, plus one more reconfiguration (costed as the one at k) when the eq. 5 chain from
    the pick does not stay free for the next ``horizon`` waypoints (to the end of the path when
    that is nearer), so that a cheap first motion into a family that soon needs another
    reconfiguration does not win.

    Args:
        pick: OMRM's transition (L, 6) [rad] for waypoint j (straight joint motions through
            each row in turn from ``q``), or None when it finds none.
        free_run: ``free_run(q_j, j, limit)``: how many of the next ``limit`` waypoints the
            eq. 5 chain from ``q_j`` (at waypoint j) tracks with free steps and motions.
        max_joint_speed: [rad/s]; max_tool_speed: [m/s] (the executor's bounds).
        corridor_m: the tool may stray at most this far [m] from the path it skips.
        queries: at most this many picks ahead; each asks for the waypoint the tool reaches at
            full speed while the previous pick's joint motion lasts (so they converge on a
            motion whose joint and tool times balance).
        horizon: waypoints the chain from a pick must stay free for (A*'s re-plan period).
    """
    w, v = max_joint_speed, max_tool_speed

    def legs(path: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        stops = [np.asarray(q, dtype=float), *np.asarray(path, dtype=float)]
        return list(pairwise(stops))

    def duration(path: np.ndarray) -> float:
        return sum(motion_time(robot, a, b, w, v) for a, b in legs(path))

    t_k = duration(path_k)

    def score(q_j: np.ndarray, j: int, t_j: float, beat: float = np.inf) -> float:
        c = t_j - path_length(tool, waypoints[waypoint_index : j + 1]) / v
        if c >= beat:
            return c  # cannot win: skip the costly free-run check of the chain
        n = min(len(waypoints) - 1 - j, horizon)
        return c if free_run(q_j, j, n) >= n else c + t_k

    best_j, best = waypoint_index, score(path_k[-1], waypoint_index, t_k)
    tried, t_j = {waypoint_index}, t_k
    for _ in range(queries):
        j = index_within(tool, waypoints, waypoint_index, v * t_j)
        if j in tried:
            break
        tried.add(j)
        path = pick(j)
        if path is None:
            break
        t_j = duration(path)
        corridor = np.vstack([np.asarray(tool, dtype=float)[None, :], waypoints[waypoint_index : j + 1]])
        if max(corridor_deviation(robot, a, b, corridor) for a, b in legs(path)) > corridor_m:
            continue
        c = score(path[-1], j, t_j, best)
        if c < best:
            best_j, best = j, c
    return best_j
