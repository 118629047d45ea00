"""What the routes and the task manager share on the way into the planner.

- :func:`request_world`: a request's own obstacles, or a snapshot of the live world; the
  planner obstacles built from a request's list are cached (:func:`cached_obstacles`, the last
  ``OBSTACLE_CACHE_SIZE`` distinct lists): clients repeat the same scene, and building is
  ~35 us an obstacle. Sharing them is as safe as sharing the live world's, which the control
  loop and every request already read at once: the planner never writes an obstacle;
- :func:`options_for`: the planner's options with a request's safety distance and speeds;
- :func:`check_goal` / :func:`check_start`: refuse a goal or start early, with the planner's
  reason (out of the grid or inside an inflated obstacle: ``OutsideGrid``, 422; out of the
  database's reach: ``UnreachableTarget``, 422; no free A* path: ``NoPath``, 409; a start
  closer than the safety distance: ``StartInCollision``, 409), instead of a task that holds;
- :func:`warm_up`: one small plan at start-up, so that the first control ticks of the first
  task do not pay for loading the planner's compiled kernels (5-10 ms each, ~70 ms in all).
"""

from __future__ import annotations

import functools
import json
import logging
import time
from collections.abc import Iterable, Sequence
from dataclasses import replace

import numpy as np

from planner import (
    HybridOptions,
    HybridPlanner,
    InvalidInput,
    Obstacle,
    OMRMOptions,
    PathResult,
    PlannerError,
    UnreachableTarget,
    make_obstacle,
    tool_position,
    warm_up_omrm,
)
from server.api.schemas import ObstacleIn
from server.live.world import World, build_obstacles

log = logging.getLogger(__name__)

OBSTACLE_CACHE_SIZE = 64

# The paper's simulation set-up (paper-sim-1): start, goal and the box that forces a reconfiguration.
WARM_UP_Q = np.array([3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0])
WARM_UP_GOAL = np.array([0.45, 0.25, 0.25])


def request_world(
    obstacles: Iterable[ObstacleIn] | None, world: World
) -> tuple[tuple[Obstacle, ...], int | None]:
    """The obstacles a request plans against and the live world version (``None``: the request's own).

    Raises:
        InvalidObstacle: a request obstacle the planner rejects.
    """
    if obstacles is not None:
        return cached_obstacles(tuple(o.model_dump_json(exclude_none=True) for o in obstacles)), None
    snap = world.snapshot()
    return snap.obstacles, snap.version


@functools.lru_cache(maxsize=OBSTACLE_CACHE_SIZE)
def cached_obstacles(specs: tuple[str, ...]) -> tuple[Obstacle, ...]:
    """:func:`~server.live.world.build_obstacles` of validated obstacle models' JSON, one string each (cached).

    Raises:
        InvalidObstacle: as ``build_obstacles`` (errors are not cached).
    """
    return build_obstacles(json.loads(s) for s in specs)


def options_for(
    base: HybridOptions,
    *,
    safety_distance: float | None = None,
    ee_clearance: float | None = None,
    shortcut: bool | None = None,
    max_joint_speed: float | None = None,
    max_tool_speed: float | None = None,
    mode: str | None = None,
) -> HybridOptions:
    """``base`` with the given fields replaced; the safety distance applies to A*, the checks and OMRM."""
    changes: dict[str, object] = {}
    if safety_distance is not None:
        changes["safety_distance"] = float(safety_distance)
        changes["omrm"] = replace(base.omrm, safety_distance=float(safety_distance))
    for name, value in (
        ("ee_clearance", ee_clearance),
        ("shortcut", shortcut),
        ("max_joint_speed", max_joint_speed),
        ("max_tool_speed", max_tool_speed),
        ("mode", mode),
    ):
        if value is not None:
            changes[name] = value
    return replace(base, **changes) if changes else base  # type: ignore[arg-type]


def check_joint_limits(planner: HybridPlanner, q: object, name: str = "q") -> np.ndarray:
    """``q`` (6,) [rad] as an array, checked against the joint limits.

    Raises:
        InvalidInput: a joint outside its limits (the message names it and its range).
    """
    r = planner.robot
    arr = np.asarray(q, dtype=np.float64).reshape(-1)
    if arr.shape != (r.n_joints,) or not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be {r.n_joints} finite joint angles [rad]; got {arr.tolist()}")
    outside = np.flatnonzero((arr < r.lower) | (arr > r.upper))
    if outside.size:
        i = int(outside[0])
        raise InvalidInput(f"{name}[{i}] = {arr[i]} rad is outside [{r.lower[i]:.4f}, {r.upper[i]:.4f}] rad")
    return arr


def check_reachable(planner: HybridPlanner, position: np.ndarray, name: str = "goal") -> None:
    """Raise :class:`UnreachableTarget` when no stored configuration reaches ``position`` (3,) [m]."""
    candidates = planner.database.query(position)
    if len(candidates) == 0:
        raise UnreachableTarget(
            f"{name} {np.round(position, 4).tolist()} m is out of the robot's reach: {candidates.reason}"
        )


def check_goal(
    planner: HybridPlanner,
    start_q: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[Obstacle],
    options: HybridOptions,
) -> PathResult:
    """The A* path from ``start_q``'s tool position to ``goal`` now; then the reachability check.

    Raises:
        OutsideGrid (also: the goal lies inside an inflated obstacle), NoPath, UnreachableTarget.
    """
    start = tool_position(planner.robot, start_q)[0]
    path = planner.path(start, goal, obstacles, options)
    check_reachable(planner, goal)
    return path


def check_start(
    planner: HybridPlanner, q: np.ndarray, obstacles: Sequence[Obstacle], options: HybridOptions
) -> None:
    """Raise :class:`~planner.StartInCollision` when ``q`` is closer than the safety distance to an obstacle.

    Uses OMRM's start verification (``verify_start``), the one public whole-body check.
    """
    if not obstacles:
        return
    check = OMRMOptions(
        safety_distance=options.safety_distance, verify_start=True, refine=False, transition_check=False
    )
    planner.reconfigure(q, tool_position(planner.robot, q)[0], obstacles, check)


def warm_up(planner: HybridPlanner, max_duration_s: float = 0.6) -> float:
    """Run a short plan (A*, the eq. 5 step, motion checks, OMRM) once; returns its wall time [s].

    Failures are logged, never raised: a cold planner is slower, not wrong.
    """
    t0 = time.perf_counter()
    box = [make_obstacle("warm-up-box", "box", [0.45, 0.25, 0.4], size=[0.3, 0.1, 0.1])]
    try:
        warm_up_omrm(planner.database)  # every kernel a reconfiguration can reach
        planner.reconfigure(WARM_UP_Q, WARM_UP_GOAL, box)
        planner.plan(WARM_UP_Q, WARM_UP_GOAL, lambda t: box, max_duration_s=max_duration_s)
    except PlannerError as exc:  # e.g. a robot or grid this set-up does not fit
        log.info("planner warm-up skipped: %s", exc)
    return time.perf_counter() - t0
