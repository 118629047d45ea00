"""What both OMRM searches share: input validation, FCL scratch, timings, results and the start's state."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from planner.collision import FREE, FclChecker, ObstacleSet, clearance_state
from planner.errors import InvalidInput, StartInCollision
from planner.robot import RobotModel

from .options import STAGES, CandidateSource, OMRMOptions, OMRMResult

# --- validation and scratch -------------------------------------------------------------

_LOCAL = threading.local()


def default_checker(robot: RobotModel) -> FclChecker:
    """A per-thread cached :class:`FclChecker` for ``robot``."""
    cache = getattr(_LOCAL, "checkers", None)
    if cache is None:
        cache = _LOCAL.checkers = {}
    ch = cache.get(id(robot))
    if ch is None or ch.robot is not robot:
        ch = cache[id(robot)] = FclChecker(robot)
    return ch


def _finite_vector(value: object, n: int, name: str, what: str, unit: str) -> np.ndarray:
    """``value`` as a contiguous finite (n,) float64 array, or InvalidInput naming ``name``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name} must be a ({n},) {what} [{unit}]; got {value!r}") from exc
    if arr.shape != (n,):
        raise InvalidInput(f"{name} must have shape ({n},) [{unit}]; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInput(f"{name} must be finite (no NaN or inf); got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def _as_joint_vector(q: object, n: int) -> np.ndarray:
    return _finite_vector(q, n, "q_current", "vector of joint angles", "rad")


def _as_target(x: object) -> np.ndarray:
    return _finite_vector(x, 3, "target", "position", "m")


# --- the algorithm ------------------------------------------------------------------------


def _timings() -> dict[str, float]:
    return dict.fromkeys(STAGES, 0.0)


def _result(
    ok: bool,
    q: np.ndarray | None,
    q_cur: np.ndarray,
    target: np.ndarray,
    error: float,
    candidates: int,
    checked: int,
    timings: dict[str, float],
    t0: float,
    **extra: Any,
) -> OMRMResult:
    """The frozen result: ``q`` (6,) [rad] copied read-only, its joint change from ``q_cur``,
    ``target`` (3,) [m] copied read-only; ``timings["total"]`` [ms] since ``t0`` set last."""
    target = np.array(target, dtype=float)
    target.setflags(write=False)
    if q is not None:
        q = np.array(q, dtype=float)
        q.setflags(write=False)
        d = (q - q_cur).tolist()
        rmse = math.hypot(*d) / math.sqrt(len(d))
        mean_abs = sum(map(abs, d)) / len(d)
    else:
        rmse = mean_abs = math.nan
    out = OMRMResult(ok, q, rmse, mean_abs, error, candidates, checked, timings, target, **extra)
    timings["total"] = (time.perf_counter() - t0) * 1e3  # the result's construction included
    return out


def _prepare(
    db: CandidateSource, q_current: object, target: object, obstacles: object, options: OMRMOptions
) -> tuple[RobotModel, np.ndarray, np.ndarray, ObstacleSet]:
    if not isinstance(options, OMRMOptions):
        raise InvalidInput(f"options must be an OMRMOptions, got {type(options).__name__}")
    robot = db.robot
    q_cur = _as_joint_vector(q_current, robot.n_joints)
    x = _as_target(target)
    ob = ObstacleSet.from_obstacles(obstacles)  # type: ignore[arg-type]
    return robot, q_cur, x, ob


def _verify_start(checker: FclChecker, q_cur: np.ndarray, ob: ObstacleSet, d_s: float) -> None:
    if not checker.is_free(q_cur, ob, d_s):
        d = checker.pair_distances(q_cur, ob)  # (K, M) [m], -1 where a capsule overlaps an obstacle
        k, m = np.unravel_index(np.argmin(d), d.shape) if d.size else (0, 0)
        if d.size == 0 or d[k, m] >= d_s:
            why = "the start configuration collides with itself or is below the mounting plane"
        else:
            link, oid = checker.robot.capsule_link[k], ob.obstacles[m].id
            if d[k, m] < 0:
                why = f"the start configuration collides: its {link} is in contact with obstacle {oid!r}"
            else:
                why = f"the start configuration is too close: its {link} is {d[k, m] * 100:.1f} cm from obstacle {oid!r}"
            why += f" (safety distance {d_s * 100:g} cm)"
        raise StartInCollision(
            f"{why}; move the arm clear (or the obstacle away) before asking for a reconfiguration"
        )


def _transition_safety(
    robot: RobotModel, q_cur: np.ndarray, ob: ObstacleSet, d_s: float
) -> tuple[float, str | None]:
    """Safety distance the transition must keep, or a reason why no transition can be free.

    A transition may not come closer than d_s, or than the start already is when an obstacle
    (a person) came closer than d_s to the current configuration: moving away is allowed,
    moving closer is not. The start's clearance is layer (a)'s lower bound (exact for
    spheres and capsules, within 1e-8 m for boxes and cylinders), less 1 mm. A start in
    contact, below the table or self-colliding has no free transition.
    """
    status, touching, d0 = clearance_state(robot, q_cur, ob, d_s)
    if status == FREE:
        return d_s, None
    if touching:
        return 0.0, "the current configuration collides with itself or the mounting plane"
    if d0 >= d_s:
        return d_s, None
    if d0 <= 1e-3:
        return 0.0, (
            f"the current configuration touches an obstacle (clearance {d0:.4f} m), so no "
            "transition from it is free; use the fallback planner"
        )
    return d0 - 1e-3, None
