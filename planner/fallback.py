"""Sampling-based joint-space fallback when OMRM finds no alternative configuration.

The paper (section IV-B): "When none of the configuration candidates stored in the database is
suitable for the obstacle avoidance, [...] we use traditional sampling-based method for the
next-step planning." Here: a compiled RRT-Connect (:func:`planner.rrt.rrt_connect`, numba)
plans in joint space from theta_{k-1} to any of a few goal configurations reaching x_k.

- :func:`plan_to_target` builds the problem from the database and the collision model: goals
  are the database candidates for x_k that are free (layer (a), then FCL), nearest (by RMSE)
  first (:func:`planner.omrm.free_candidates`); the compiled planner checks its edges with the
  fast motion check (:mod:`planner.collision.sweep`) and shortcuts the path, and every edge
  of the path returned is verified with :func:`planner.collision.motion_free` (exact).
- :func:`reconfigure_or_plan` is OMRM with this planner behind it: when a latency bound ends
  OMRM's search before it decided every free candidate (``failure="budget"``), the fallback
  plans to the nearest free candidates, and its path's end is the answer.
- :func:`plan_joint_path` is OMPL's RRT-Connect (ompl 2.0.1 nanobind bindings) with a Python
  validity callable and an optional motion check (behaviour passed in): the baseline of
  ``hybrid-planner bench compare`` and ``bench fallback``.

Failures are results, never exceptions: ``FallbackResult(ok=False, reason=...)``.
Units: [rad], [m]; joint bounds are the robot's limits (+-2 pi for UR arms).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np

from planner.collision import (
    FclChecker,
    ObstacleSet,
    check_safety,
)
from planner.errors import InvalidInput
from planner.obstacles import Obstacle
from planner.omrm import OMRMOptions, OMRMResult, free_candidates, reconfigure
from planner.omrm.options import BUDGET
from planner.rrt import RRTOptions, rrt_connect

Validity = Callable[[np.ndarray], bool]
MotionCheck = Callable[[np.ndarray, np.ndarray], bool]


@dataclass(frozen=True, eq=False)
class FallbackResult:
    """Outcome of the fallback planner.

    Attributes:
        ok: a verified path was found.
        path: (M, 6) [rad] joint waypoints from the start to a goal (M >= 2), or None.
        reason: why ``ok`` is False (None otherwise).
        time_ms: wall time [ms] of the whole call.
        goal: (6,) [rad] the goal configuration reached, or None.
    """

    ok: bool
    path: np.ndarray | None
    reason: str | None
    time_ms: float
    goal: np.ndarray | None = None


def joint_vector(name: str, q: object, n: int) -> np.ndarray:
    """``q`` as a finite float64 (n,) joint vector [rad], or :class:`InvalidInput` naming ``name``."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be a finite ({n},) vector [rad]; got shape {arr.shape}")
    return arr


def plan_joint_path(
    q_start: object,
    goals: object,
    is_valid: Validity,
    *,
    lower: object,
    upper: object,
    time_limit_s: float = 0.5,
    motion_check: MotionCheck | None = None,
    resolution: float = 0.002,
    simplify: bool = True,
    seed: int | None = None,
) -> FallbackResult:
    """RRT-Connect from ``q_start`` to any of ``goals`` within the joint bounds.

    Args:
        q_start: (n,) [rad] start configuration.
        goals: (G, n) [rad] goal configurations (any one will do).
        is_valid: configuration (n,) -> bool (a Python bool is passed on to OMPL).
        lower, upper: (n,) [rad] joint bounds.
        time_limit_s: OMPL's time budget [s] (simplification gets a tenth more).
        motion_check: optional (q0, q1) -> bool run on every segment of the final path; a
            failing segment fails the attempt (retried with a finer OMPL resolution while
            time remains).
        resolution: OMPL's state validity checking resolution (fraction of the space extent).
        simplify: shortcut and smooth the path (``SimpleSetup.simplifySolution``).
        seed: OMPL's random seed (global to the process; set it for reproducible tests).

    Raises:
        InvalidInput: bad shapes, non-finite values or a non-positive time limit.
    """
    t0 = time.perf_counter()
    lo, hi, start, G = _joint_problem(q_start, goals, lower, upper, time_limit_s)

    def valid(q: np.ndarray) -> bool:
        return bool(np.all(q >= lo) and np.all(q <= hi)) and bool(is_valid(q))

    if not valid(start):
        return FallbackResult(
            False, None, "the start configuration is invalid (collides or out of bounds)", _ms_since(t0)
        )
    good = [g for g in G if valid(g)]
    if not good:
        return FallbackResult(
            False, None, f"none of the {len(G)} goal configurations is valid", _ms_since(t0)
        )
    rrt = _RRTConnect(lo, hi, start, good, valid, seed)
    res_now = float(resolution)
    attempt = 0
    last_reason = "no path found"
    deadline = t0 + float(time_limit_s)
    while True:
        budget = deadline - time.perf_counter()
        if budget <= 1e-4:
            break
        attempt += 1
        path = rrt.solve(res_now, budget, max(0.1 * float(time_limit_s), 1e-3) if simplify else None)
        if path is None:
            last_reason = f"RRT-Connect found no path within {time_limit_s * 1e3:.0f} ms"
            break
        bad = _failing_segment(path, motion_check)
        if bad is None:
            goal = path[-1].copy()
            for arr in (path, goal):
                arr.setflags(write=False)
            return FallbackResult(True, path, None, _ms_since(t0), goal)
        last_reason = f"segment {bad} of the planned path failed the motion check (attempt {attempt})"
        res_now /= 4.0
    return FallbackResult(False, None, last_reason, _ms_since(t0))


def _ms_since(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def _joint_problem(
    q_start: object, goals: object, lower: object, upper: object, time_limit_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validated (lower (n,), upper (n,), start (n,), goals (G, n)) [rad]; InvalidInput otherwise."""
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    n = lo.size
    start = joint_vector("q_start", q_start, n)
    G = np.asarray(goals, dtype=np.float64)
    if G.ndim == 1:
        G = G[None]
    if G.ndim != 2 or G.shape[1] != n or G.shape[0] == 0 or not np.all(np.isfinite(G)):
        raise InvalidInput(f"goals must be a finite (G, {n}) array with G >= 1; got shape {G.shape}")
    if not (math.isfinite(time_limit_s) and time_limit_s > 0.0):
        raise InvalidInput(f"time_limit_s must be a finite number > 0 [s], got {time_limit_s!r}")
    return lo, hi, start, G


def _failing_segment(path: np.ndarray, motion_check: MotionCheck | None) -> int | None:
    """The first segment i (path[i] -> path[i + 1]) that fails ``motion_check``, or None."""
    if motion_check is None:
        return None
    return next((i for i in range(len(path) - 1) if not motion_check(path[i], path[i + 1])), None)


class _RRTConnect:
    """OMPL's RRT-Connect in the box [min lower, max upper]^n from ``start`` to any of ``goals``.

    One fresh ``SimpleSetup`` per :meth:`solve` (an attempt); the seed is set once, here.
    """

    def __init__(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        start: np.ndarray,
        goals: list[np.ndarray],
        valid: Validity,
        seed: int | None,
    ) -> None:
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_WARN)
        if seed is not None:
            ou.RNG.setSeed(int(seed))
        self.n = n = lo.size
        self.space = ob.RealVectorStateSpace(n)
        self.space.setBounds(float(lo.min()), float(hi.max()))
        self.start, self.goals = start, goals
        buf = np.empty(n)

        def checker(state) -> bool:  # type: ignore[no-untyped-def]
            for i in range(n):
                buf[i] = state[i]
            return valid(buf)

        self.checker = checker

    def solve(self, resolution: float, budget_s: float, simplify_s: float | None) -> np.ndarray | None:
        """One attempt: the (M, n) [rad] path, simplified within ``simplify_s`` [s] unless None; None if none found."""
        from ompl import base as ob
        from ompl import geometric as og

        n, space = self.n, self.space
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(self.checker)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(resolution)
        s = space.allocState()
        s[0:n] = self.start.tolist()
        goal_states = ob.GoalStates(si)
        for g in self.goals:
            st = space.allocState()
            st[0:n] = g.tolist()
            goal_states.addState(st)
        ss.setStartState(s)
        ss.setGoal(goal_states)
        ss.setPlanner(og.RRTConnect(si))
        ss.solve(budget_s)
        if not ss.haveExactSolutionPath():
            return None
        if simplify_s is not None:
            ss.simplifySolution(simplify_s)
        return np.array([[st[i] for i in range(n)] for st in ss.getSolutionPath().getStates()])


def plan_to_target(
    db,  # type: ignore[no-untyped-def]
    q_start: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    *,
    safety: float = 0.02,
    time_limit_s: float = 0.5,
    n_goals: int = 5,
    max_step_m: float = 0.01,
    checker: FclChecker | None = None,
    seed: int | None = None,
) -> FallbackResult:
    """Plan a joint path from ``q_start`` (6,) [rad] to a configuration reaching ``target`` (3,) [m].

    Goals: up to ``n_goals`` database candidates for ``target`` that are collision-free, in
    ascending RMSE from ``q_start`` (theta6 kept from it; :func:`planner.omrm.free_candidates`).
    The compiled RRT-Connect (:func:`planner.rrt.rrt_connect`) plans to any of them with
    safety distance ``safety`` [m] and motion resolution ``max_step_m`` [m]; every edge of
    its path is verified by :func:`planner.collision.motion_free`. ``seed``: the planner's
    first seed (None: 0), so a call is reproducible.

    Raises:
        InvalidInput: bad q_start, n_goals, target or safety. InvalidObstacle: a bad obstacle.
    """
    t0 = time.perf_counter()
    robot = db.robot
    start = joint_vector("q_start", q_start, robot.n_joints)
    if not isinstance(n_goals, int) or n_goals < 1:
        raise InvalidInput(f"n_goals must be an integer >= 1, got {n_goals!r}")
    ch = checker if checker is not None else FclChecker(robot)
    goals = free_candidates(db, start, target, obstacles, safety_distance=safety, limit=n_goals, checker=ch)
    d_s, ob = check_safety(safety), ObstacleSet.from_obstacles(obstacles)  # validated just above
    if goals.candidates == 0:
        return FallbackResult(False, None, f"no database candidates: {goals.reason}", _ms_since(t0))
    if len(goals) == 0:
        return FallbackResult(
            False,
            None,
            f"no collision-free goal: all {goals.candidates} database candidates for the target collide",
            _ms_since(t0),
        )
    remaining = float(time_limit_s) - (time.perf_counter() - t0)
    if remaining <= 1e-4:
        return FallbackResult(False, None, "time budget spent choosing goals", _ms_since(t0))
    res = rrt_connect(
        robot, start, goals.q, ob, d_s, time_limit_s=remaining, options=RRTOptions(max_step_m=max_step_m),
        checker=ch, seed=seed,
    )  # fmt: skip
    return FallbackResult(res.ok, res.path, res.reason, _ms_since(t0), res.goal)


@dataclass(frozen=True, eq=False)
class Reconfiguration:
    """OMRM's answer, or the fallback's path when a latency bound ended OMRM's search.

    Attributes:
        omrm: OMRM's result (``fallback_tried`` set, and the fallback's reason added to
            ``reason`` when it failed too).
        path: (M, 6) [rad] the fallback's verified joint path from the current configuration
            (M >= 2) when it answered, else None.
        fallback: the fallback's result when it ran, else None.
    """

    omrm: OMRMResult
    path: np.ndarray | None = None
    fallback: FallbackResult | None = None

    @property
    def q(self) -> np.ndarray | None:
        """(6,) [rad] the answer: the path's end, OMRM's configuration, or None."""
        return self.path[-1] if self.path is not None else self.omrm.q


def reconfigure_or_plan(
    db,  # type: ignore[no-untyped-def]
    q_current: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    options: OMRMOptions,
    *,
    time_limit_s: float = 0.25,
    checker: FclChecker | None = None,
    seed: int | None = None,
) -> Reconfiguration:
    """:func:`planner.omrm.reconfigure`, then :func:`plan_to_target` when a bound ended it.

    Only ``failure == "budget"`` runs the fallback (with ``options.safety_distance`` and
    ``options.max_step_m``, in ``time_limit_s`` [s]); an answer, "unreachable" and "none free"
    (every candidate shown colliding) are returned as they are.

    Raises:
        InvalidInput, InvalidObstacle, StartInCollision: as :func:`planner.omrm.reconfigure`.
    """
    ob = ObstacleSet.from_obstacles(obstacles)
    res = reconfigure(db, q_current, target, ob, options, checker)
    if res.failure != BUDGET:
        return Reconfiguration(res)
    found = plan_to_target(
        db, q_current, target, ob, safety=options.safety_distance, time_limit_s=time_limit_s,
        max_step_m=options.max_step_m, checker=checker, seed=seed,
    )  # fmt: skip
    if found.ok:
        return Reconfiguration(replace(res, fallback_tried=True), found.path, found)
    tried = replace(res, fallback_tried=True, reason=f"{res.reason}; fallback: {found.reason}")
    return Reconfiguration(tried, None, found)
