"""Reconfiguring towards a waypoint ahead (adaptive mode of :mod:`planner.hybrid`).

A reconfiguration is a straight joint motion at the joint-speed limit, and the tool point
covers little of the A* path meanwhile: on hover-near-path each of the adaptive mode's
reconfigurations spent 0.2-0.6 s moving the wrist while the tool advanced one waypoint. The
executor may instead ask OMRM for a configuration at a waypoint a few steps ahead, so the
tool advances along the path during the joint motion and one reconfiguration serves every
waypoint it skips. This module holds the geometry of that choice; the planner makes the
OMRM queries and checks every motion as it checks any other (OMRM's transition check, then
the executor's per-tick checks and speed limit).

A motion to a waypoint ahead is accepted only when its tool point stays inside the A*
corridor (within ``ee_clearance`` of the path it replaces: the grid was inflated by
``ee_clearance + d_s``, so the tool keeps clear of what A* kept it clear of) and when it is
expected to reach the goal sooner than the reconfiguration at the current waypoint followed
by the path at full tool speed (:func:`motion_time`, :func:`path_length`).
"""

from __future__ import annotations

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


def index_within(start: np.ndarray, waypoints: np.ndarray, k: int, reach_m: float) -> int:
    """The furthest index j >= k of ``waypoints`` (W, 3) [m] whose path from ``start`` (3,)
    through ``waypoints[k..j]`` is at most ``reach_m`` [m] long (k itself at least)."""
    pts = np.vstack([np.asarray(start, dtype=float)[None, :], waypoints[k:]])
    along = np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))  # (W - k,)
    return k + max(int(np.searchsorted(along, reach_m, side="right")) - 1, 0)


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
