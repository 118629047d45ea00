"""Checks of straight joint-space motions: samples, coarse proofs, budgeted walks, verdicts.

:func:`motion_free` and :func:`check_motion` walk q0 -> q1 with layer (a) on every sample
(no capsule point moves more than ``max_step_m`` between samples) and let FCL decide the
AMBIGUOUS ones; :func:`coarse_collides` is a cheap proof that a motion is not free.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput
from planner.kinematics import as_configurations
from planner.kinematics.capsules import _fast_configurations, robot_arrays
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .bounds import COLLIDING, FREE, HIT_MARGIN_M, TOL_M
from .conservative import pairs_open
from .fcl_checker import FclChecker
from .obstacle_set import ObstacleSet, check_safety
from .walk import UNFINISHED, _coarse_kernel, _motion_kernel

_NO_RECORD = np.empty(0)


def _walk(
    robot: RobotModel,
    q0: np.ndarray,
    q1: np.ndarray,
    ob: ObstacleSet,
    d_s: float,
    max_step_m: float,
    t_start: float,
    check_first: bool,
    checks: bool,
    ts_out: np.ndarray,
    n_coarse: int = 0,
    max_samples: int = 0,
    visited: np.ndarray | None = None,
) -> tuple[int, float, int]:
    ra = robot_arrays(robot)
    if visited is None:
        visited = np.zeros(1, dtype=np.int64)
    status, t, count = _motion_kernel(
        ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, ra.lever, q0, q1, float(t_start), check_first,
        float(max_step_m), checks, ra.radius, ra.plane_checked, float(robot.mounting_plane_z), ra.self_pairs,
        ob.packed, d_s, TOL_M, HIT_MARGIN_M, ts_out, int(n_coarse), int(max_samples), visited,
    )  # fmt: skip
    return int(status), float(t), int(count)


def _check_step(max_step_m: float) -> float:
    v = float(max_step_m)
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidInput(f"max_step_m must be a finite length > 0 [m], got {max_step_m!r}")
    return v


def motion_samples(robot: RobotModel, q0: object, q1: object, max_step_m: float = 0.01) -> np.ndarray:
    """Parameters t (S,) in [0, 1] along q0 -> q1 at which :func:`motion_free` checks.

    No capsule-axis point moves more than ``max_step_m`` [m] between neighbours (see
    ``_motion_kernel`` for the bound).
    """
    Q0 = as_configurations(q0, robot.n_joints, "q0")[0]
    Q1 = as_configurations(q1, robot.n_joints, "q1")[0]
    step = _check_step(max_step_m)
    cap = 1024
    while True:
        ts = np.empty(cap)
        _, _, count = _walk(robot, Q0, Q1, ObstacleSet.from_obstacles([]), 0.0, step, 0.0, True, False, ts)
        if count >= 0:
            return ts[:count].copy()
        cap *= 8


def coarse_collides(
    robot: RobotModel, q0: np.ndarray, q1: np.ndarray, ob: ObstacleSet, safety: float, n: int
) -> tuple[bool, int]:
    """(True when one of n evenly spread samples of q0 -> q1 certainly collides, samples used).

    The samples are t = (c + 0.5) / n, checked from the middle outwards (bit-reversed
    order) until the first one layer (a) proves colliding with an obstacle. A cheap proof
    that a motion is not free; False proves nothing (self and plane collisions are not
    looked at). q0, q1: validated (6,) float64 [rad].
    """
    if n <= 0 or len(ob) == 0:
        return False, 0
    ra = robot_arrays(robot)
    hit, used = _coarse_kernel(
        ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, ra.radius, ob.packed, q0, q1, float(safety),
        TOL_M, HIT_MARGIN_M, int(n),
    )  # fmt: skip
    return bool(hit), int(used)


# An AMBIGUOUS walk sample decided by FCL costs about this many compiled samples (layer (a)
# on the sample again to find the open pairs, placing the capsules, FCL on the open pairs).
FCL_SAMPLE_COST = 40


@dataclass(frozen=True)
class MotionVerdict:
    """Outcome of :func:`check_motion`.

    Attributes:
        status: FREE (every sample free), COLLIDING (a sample collides, at ``t``) or
            UNFINISHED (the sample budget ran out at ``t`` before a verdict).
        t: parameter in [0, 1] of the colliding sample or of the stop; None when FREE.
        samples: work spent: layer (a) samples plus ``FCL_SAMPLE_COST`` per FCL-decided one.
        fcl: samples decided by FCL.
    """

    status: int
    t: float | None
    samples: int
    fcl: int

    @property
    def free(self) -> bool:
        return self.status == FREE


def check_motion(
    robot: RobotModel,
    q0: np.ndarray,
    q1: np.ndarray,
    ob: ObstacleSet,
    d_s: float,
    max_step_m: float,
    checker: FclChecker | None = None,
    *,
    coarse: int = 0,
    budget: int = 0,
) -> MotionVerdict:
    """:func:`motion_free` for validated input, with a work budget and its accounting.

    Args:
        q0, q1: (6,) float64 [rad], finite (not re-validated).
        ob: packed obstacles; d_s: safety distance [m] (validated); max_step_m: [m] > 0.
        coarse: evenly spread samples classified first (see :func:`motion_free`).
        budget: stop with UNFINISHED once this much work (``MotionVerdict.samples``) is
            spent; 0 for no limit.
    """
    visited = np.zeros(1, dtype=np.int64)
    t, first, fcl_count = 0.0, True, 0
    n_coarse = int(coarse)
    while True:
        left = 0 if budget <= 0 else max(budget - int(visited[0]) - FCL_SAMPLE_COST * fcl_count, 0)
        if budget > 0 and left == 0:
            return MotionVerdict(UNFINISHED, t, int(visited[0]) + FCL_SAMPLE_COST * fcl_count, fcl_count)
        limit = 0 if budget <= 0 else int(visited[0]) + left
        status, t, _ = _walk(
            robot, q0, q1, ob, d_s, max_step_m, t, first, True, _NO_RECORD, n_coarse, limit, visited
        )
        n_coarse = 0
        work = int(visited[0]) + FCL_SAMPLE_COST * fcl_count
        if status == FREE:
            return MotionVerdict(FREE, None, work, fcl_count)
        if status in (COLLIDING, UNFINISHED):
            return MotionVerdict(status, t, work, fcl_count)
        # AMBIGUOUS: layer (a) found no self or plane collision at this sample (those checks are
        # exact), so FCL looks at the obstacle pairs layer (a) left open only.
        fcl_checker = checker if checker is not None else FclChecker(robot)
        q = q0 + t * (q1 - q0)
        fcl_count += 1
        if not fcl_checker.is_free(q, ob, d_s, self_check=False, pairs=pairs_open(robot, q, ob, d_s)):
            return MotionVerdict(COLLIDING, t, work + FCL_SAMPLE_COST, fcl_count)
        if t >= 1.0:
            return MotionVerdict(FREE, None, work + FCL_SAMPLE_COST, fcl_count)
        first = False


def motion_free(
    robot: RobotModel,
    q0: object,
    q1: object,
    obstacle_set: ObstacleSet | Iterable[Obstacle],
    safety: float,
    max_step_m: float = 0.01,
    checker: FclChecker | None = None,
    coarse: int = 0,
) -> tuple[bool, float | None]:
    """Check the straight joint-space motion q0 -> q1 (6,) [rad] at samples ``max_step_m`` apart.

    ``coarse`` > 0 first classifies that many evenly spread samples and stops at the first
    certainly colliding one (its t is then returned, not necessarily the first hit).

    Samples (see :func:`motion_samples`) are classified in order by layer (a), compiled, and
    the walk stops at the first sample that is not FREE: a COLLIDING verdict is final (an
    attained point of a link axis is 2 mm inside the safety distance (boxes, cylinders; 10 µm
    for spheres and capsules), or an exact self or
    plane collision), an AMBIGUOUS one is decided by FCL and the walk resumes after it when
    FCL finds it free. Between two accepted samples no capsule point moves more than
    ``max_step_m``, so the continuous motion keeps a clearance of at least
    ``safety - max_step_m / 2`` (1.5 cm with the defaults d_s = 0.02 m and 0.01 m).

    Pass an :class:`ObstacleSet` packed once (per control tick) rather than a list: a list
    is validated and packed, and its FCL objects built, on every call.

    Returns:
        (True, None) when every sample is free, else (False, t) with t in [0, 1] the first
        colliding sample's parameter.
    """
    n = robot.n_joints
    Q0 = _fast_configurations(q0, n)[0] if np.shape(q0) == (n,) else as_configurations(q0, n, "q0")[0]  # type: ignore[call-overload]
    Q1 = _fast_configurations(q1, n)[0] if np.shape(q1) == (n,) else as_configurations(q1, n, "q1")[0]  # type: ignore[call-overload]
    v = check_motion(
        robot,
        Q0,
        Q1,
        ObstacleSet.from_obstacles(obstacle_set),
        check_safety(safety),
        _check_step(max_step_m),
        checker,
        coarse=coarse,
    )
    return (True, None) if v.status == FREE else (False, v.t)
