"""Sampling-based joint-space baselines of Table I: PRM* and RRT* (ompl 2.0.1), with the collision model.

The problem (section V): from the start configuration to any configuration whose tool point
is within zeta of the goal position, without collision. Pieces, each usable on its own:

- :func:`goal_configurations`: the goal set. Database candidates for the goal position
  (every one within zeta), each joint moved to the 2 pi-equivalent angle nearest the start
  that lies within the joint limits, theta6 kept from the start, free by the validity
  checker; either the ``count`` nearest by RMSE (``order="nearest"``, the candidates OMRM
  ranks first) or ``count`` drawn at random (``order="random"``: any configuration reaching
  the goal, as a position-only goal sampled by IK in MoveIt).
- :class:`StateValidity`: configuration -> bool with the safety distance. ``"layered"``: the
  conservative layer of :mod:`planner.collision` decides FREE and COLLIDING (both verdicts
  are guaranteed there: FREE never hides a collision, COLLIDING needs an attained distance
  ``collision.HIT_MARGIN_M`` below d_s or an exact self/plane hit) and FCL decides the
  AMBIGUOUS rest;
  ``"fcl"``: :meth:`FclChecker.is_free` on every state. Same answers; the bench measures both.
- :class:`MotionValidity`: the straight joint motion between two states, checked with
  :func:`planner.collision.motion_free` (no capsule point moves more than ``max_step_m``
  between checked samples) after a few coarse samples that reject most colliding edges
  cheaply. It replaces OMPL's discrete motion validator, so every edge a planner keeps is
  verified at that resolution, not at a fraction of the space extent.
- :func:`solve_joint_space`: the OMPL set-up, robot-agnostic (behaviour passed in):
  ``RealVectorStateSpace`` with per-joint bounds, the two checks, a ``GoalStates`` goal,
  ``PathLengthOptimizationObjective`` for the optimal planners, one of ``PLANNERS``.

Joint bounds are the robot's limits (+-2 pi for the UR5e), not +-pi: the paper-sim start has
theta1 = 3.09 rad, 0.05 rad below pi, and the goal configurations nearest to it have
theta1 > pi. With +-pi bounds those are out of the space, and the planner's only way to them
turns the base by about 2 pi the other way round. OMRM uses the same limits.

OMPL 2.0.1 bindings, what this module works around (see also /work/shared/NOTES.md):
- PRM/PRM* grow the roadmap on the calling thread but look for solutions on a second thread,
  which also adds the goal states after the first. A goal state is checked with our Python
  validity callback; the solving thread holds the GIL, so PRM* with more than one goal state
  deadlocks at the join. :func:`solve_joint_space` therefore adds the goal states to the
  roadmap one by one on the calling thread (one zero-time ``solve`` per goal), so the second
  thread never calls Python.
- ``setIntermediateSolutionCallback`` rejects Python callables: the time to the first
  solution is measured by a separate solve with ``stop_at_first=True`` (the objective's cost
  threshold set to +inf, so PRM* and RRT* stop at their first exact solution).
- Validity callbacks must return a Python ``bool`` (``np.bool_`` raises ``std::bad_cast``).

Units: [rad], [m].
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from benchmarks.baselines import require
from planner.collision import (
    AMBIGUOUS,
    COLLIDING,
    FREE,
    FclChecker,
    ObstacleSet,
    check_safety,
    classify,
    motion_free,
)
from planner.errors import InvalidInput
from planner.fallback import joint_vector
from planner.obstacles import Obstacle
from planner.robot import RobotModel

PLANNERS: dict[str, str] = {"prm_star": "PRMstar", "rrt_star": "RRTstar", "rrt_connect": "RRTConnect"}
OPTIMAL = ("prm_star", "rrt_star")
VALIDITY_MODES = ("layered", "fcl")
GOAL_ORDERS = ("nearest", "random")
TWO_PI = 2.0 * math.pi

Validity = Callable[[np.ndarray], bool]
MotionCheck = Callable[[np.ndarray, np.ndarray], bool]


# --- collision checks handed to OMPL --------------------------------------------------------


@dataclass
class CheckStats:
    """Counters of a validity or motion check: calls, FCL confirmations, time spent [ms]."""

    calls: int = 0
    fcl: int = 0
    time_ms: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"calls": self.calls, "fcl": self.fcl, "time_ms": self.time_ms}


class StateValidity:
    """Configuration (6,) [rad] -> free with safety distance ``safety`` [m] (obstacles, self, plane).

    Args:
        robot: the robot model.
        obstacles: the static obstacles.
        safety: d_s [m].
        mode: ``"layered"`` (conservative layer, FCL for the ambiguous) or ``"fcl"``.
        checker: FCL scratch (not thread-safe; one per planner thread).
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: ObstacleSet | Iterable[Obstacle] | None,
        safety: float,
        *,
        mode: str = "layered",
        checker: FclChecker | None = None,
    ) -> None:
        if mode not in VALIDITY_MODES:
            raise InvalidInput(f"validity mode must be one of {', '.join(VALIDITY_MODES)}; got {mode!r}")
        self.robot = robot
        self.obstacles = ObstacleSet.from_obstacles(obstacles)
        self.safety = check_safety(safety)
        self.mode = mode
        self.checker = checker if checker is not None else FclChecker(robot)
        self.stats = CheckStats()

    def __call__(self, q: np.ndarray) -> bool:
        t0 = time.perf_counter()
        s = self.stats
        s.calls += 1
        if self.mode == "fcl":
            s.fcl += 1
            free = self.checker.is_free(q, self.obstacles, self.safety)
        else:
            status = classify(self.robot, q, self.obstacles, self.safety)[0]
            if status == FREE:
                free = True
            elif status == COLLIDING:
                free = False
            else:
                assert status == AMBIGUOUS
                s.fcl += 1
                free = self.checker.is_free(q, self.obstacles, self.safety)
        s.time_ms += (time.perf_counter() - t0) * 1e3
        return bool(free)

    def many(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bool for configurations (N, 6), batched through the conservative layer."""
        Q = np.ascontiguousarray(Q, dtype=np.float64).reshape(-1, self.robot.n_joints)
        if self.mode == "fcl":
            return np.array([self(q) for q in Q], dtype=bool)
        t0 = time.perf_counter()
        status = classify(self.robot, Q, self.obstacles, self.safety)
        out = status == FREE
        for i in np.flatnonzero(status == AMBIGUOUS):
            self.stats.fcl += 1
            out[i] = self.checker.is_free(Q[i], self.obstacles, self.safety)
        self.stats.calls += int(Q.shape[0])
        self.stats.time_ms += (time.perf_counter() - t0) * 1e3
        return out


class MotionValidity:
    """Straight joint motion q0 -> q1 free with ``safety`` [m], samples at most ``max_step_m`` [m] apart.

    Wraps :func:`planner.collision.motion_free` (conservative layer on every sample, FCL on
    the samples it cannot prove free); shares the FCL scratch of a :class:`StateValidity`.
    ``coarse`` evenly spread samples go first through the conservative layer alone: a
    certain collision among them rejects the motion without walking it (most edges an
    optimal planner tries end inside the box, the table or the arm itself).
    """

    def __init__(self, validity: StateValidity, max_step_m: float = 0.01, coarse: int = 8) -> None:
        if not (math.isfinite(max_step_m) and max_step_m > 0.0):
            raise InvalidInput(f"max_step_m must be a finite length > 0 [m], got {max_step_m!r}")
        if not isinstance(coarse, int) or coarse < 0:
            raise InvalidInput(f"coarse must be an integer >= 0, got {coarse!r}")
        self.validity = validity
        self.max_step_m = float(max_step_m)
        self._coarse_t = np.linspace(0.0, 1.0, coarse + 2)[1:-1, None] if coarse else None
        self.stats = CheckStats()
        self.rejected_coarse = 0

    def __call__(self, q0: np.ndarray, q1: np.ndarray) -> bool:
        t0 = time.perf_counter()
        v = self.validity
        self.stats.calls += 1
        if self._coarse_t is not None:
            Q = q0 + self._coarse_t * (q1 - q0)
            if np.any(classify(v.robot, Q, v.obstacles, v.safety) == COLLIDING):
                self.rejected_coarse += 1
                self.stats.time_ms += (time.perf_counter() - t0) * 1e3
                return False
        before = v.checker.queries
        ok = motion_free(v.robot, q0, q1, v.obstacles, v.safety, self.max_step_m, v.checker)[0]
        self.stats.fcl += v.checker.queries - before
        self.stats.time_ms += (time.perf_counter() - t0) * 1e3
        return bool(ok)


# --- goal set ---------------------------------------------------------------------------------


def nearest_equivalents(
    cand: np.ndarray, q_start: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """Full configurations (C, 6) from database candidates (C, 5): each joint at the 2 pi-equivalent
    angle nearest ``q_start`` (6,), moved back inside [lower, upper] when needed; theta6 = q_start[5].

    Rows that cannot be brought inside the limits hold NaN.
    """
    C = cand.shape[0]
    n = q_start.shape[0]
    Q = np.repeat(q_start[None, :], C, axis=0)
    k = cand.shape[1]
    d = cand - q_start[:k]
    d -= TWO_PI * np.floor(d / TWO_PI + 0.5)
    v = q_start[:k] + d
    v = np.where(v > upper[:k], v - TWO_PI, v)
    v = np.where(v < lower[:k], v + TWO_PI, v)
    Q[:, :k] = v
    outside = np.any((Q < lower) | (Q > upper), axis=1)
    Q[outside] = np.nan
    assert Q.shape == (C, n)
    return Q


def goal_configurations(
    db: Any,
    q_start: object,
    target: object,
    validity: StateValidity,
    *,
    count: int = 10,
    order: str = "nearest",
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Up to ``count`` free configurations (G, 6) [rad] reaching ``target`` (3,) [m] within zeta.

    Args:
        db: the configuration database (``db.query``, ``db.robot``).
        q_start: (6,) [rad] start configuration (angles are taken nearest to it; theta6 kept).
        target: (3,) [m] goal tool position.
        validity: the state check (safety distance included).
        count: how many goal configurations.
        order: ``"nearest"`` (ascending RMSE from the start) or ``"random"`` (uniform, from ``rng``).
        rng: random generator for ``order="random"``.

    Returns:
        (G, 6), G <= count; G = 0 when the database has no free candidate.
    """
    if order not in GOAL_ORDERS:
        raise InvalidInput(f"order must be one of {', '.join(GOAL_ORDERS)}; got {order!r}")
    if not isinstance(count, int | np.integer) or count < 1:
        raise InvalidInput(f"count must be an integer >= 1, got {count!r}")
    robot = db.robot
    q0 = np.asarray(q_start, dtype=np.float64)
    cands = db.query(np.asarray(target, dtype=np.float64))
    if len(cands) == 0:
        return np.empty((0, robot.n_joints))
    Q = nearest_equivalents(np.asarray(cands.q, dtype=np.float64), q0, robot.lower, robot.upper)
    inside = np.flatnonzero(np.isfinite(Q[:, 0]))
    if order == "nearest":
        rmse = np.sqrt(np.mean((Q[inside] - q0) ** 2, axis=1))
        ranked = inside[np.argsort(rmse, kind="stable")]
    else:
        ranked = (rng if rng is not None else np.random.default_rng()).permutation(inside)
    goals: list[np.ndarray] = []
    for b0 in range(0, ranked.size, 64):
        rows = ranked[b0 : b0 + 64]
        free = validity.many(Q[rows])
        for i in rows[free]:
            goals.append(Q[i])
            if len(goals) == count:
                return np.stack(goals)
    return np.stack(goals) if goals else np.empty((0, robot.n_joints))


# --- the OMPL set-up ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of :func:`solve_joint_space`.

    Attributes:
        ok: an exact solution (start to one of the goals) was found.
        path: (M, 6) [rad] the solution path's states as OMPL returns them, or None.
        planner: key of :data:`PLANNERS`.
        status: OMPL's planner status as text.
        time_ms: wall time of the whole call [ms] (set-up, solve, simplification).
        solve_ms: time inside the main ``solve`` [ms].
        goal_index: which goal the path ends in, or None.
        reason: why ``ok`` is False (None otherwise).
        stats: counters (validity and motion checks, PRM* milestones / RRT* iterations).
    """

    ok: bool
    path: np.ndarray | None
    planner: str
    status: str
    time_ms: float
    solve_ms: float
    goal_index: int | None = None
    reason: str | None = None
    stats: dict[str, Any] = field(default_factory=dict)


def solve_joint_space(
    q_start: object,
    goals: object,
    is_valid: Validity,
    motion_valid: MotionCheck | None,
    *,
    lower: object,
    upper: object,
    planner: str = "prm_star",
    time_limit_s: float = 0.5,
    stop_at_first: bool = False,
    simplify_s: float | None = None,
) -> PlanResult:
    """Plan from ``q_start`` to any of ``goals`` with an OMPL planner.

    Args:
        q_start: (n,) [rad] start configuration.
        goals: (G, n) [rad] goal configurations (all must be valid).
        is_valid: configuration (n,) -> bool.
        motion_valid: (q0, q1) -> bool for OMPL's motion validator; None keeps OMPL's discrete
            checker (states 1 % of the space extent apart).
        lower, upper: (n,) [rad] joint bounds.
        planner: a key of :data:`PLANNERS`.
        time_limit_s: the solve budget [s] (PRM* and RRT* use all of it unless ``stop_at_first``).
        stop_at_first: set the objective's cost threshold to +inf: the planner returns at its
            first exact solution (how the time to the first solution is measured).
        simplify_s: run OMPL's path simplifier for this long [s] after an exact solution.

    Raises:
        InvalidInput: bad shapes, an unknown planner, a non-positive time limit.
        BaselineUnavailable: ompl is not installed.
    """
    require("ompl")
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    t0 = time.perf_counter()
    if planner not in PLANNERS:
        raise InvalidInput(f"planner must be one of {', '.join(PLANNERS)}; got {planner!r}")
    if not (math.isfinite(time_limit_s) and time_limit_s > 0.0):
        raise InvalidInput(f"time_limit_s must be a finite number > 0 [s], got {time_limit_s!r}")
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    n = lo.size
    start = joint_vector("q_start", q_start, n)
    G = np.asarray(goals, dtype=np.float64)
    if G.ndim != 2 or G.shape[1] != n or G.shape[0] == 0 or not np.all(np.isfinite(G)):
        raise InvalidInput(f"goals must be a finite (G, {n}) array with G >= 1; got shape {G.shape}")

    def elapsed() -> float:
        return (time.perf_counter() - t0) * 1e3

    def fail(reason: str, status: str = "INVALID", solve_ms: float = 0.0, **stats: Any) -> PlanResult:
        return PlanResult(False, None, planner, status, elapsed(), solve_ms, reason=reason, stats=stats)

    def inside(q: np.ndarray) -> bool:
        return bool(np.all(q >= lo) and np.all(q <= hi))

    if not (inside(start) and is_valid(start)):
        return fail("the start configuration is invalid (collides or is outside the bounds)")
    if not all(inside(g) and is_valid(g) for g in G):
        return fail("every goal configuration must be valid and inside the bounds")

    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    buf = np.empty(n)
    buf2 = np.empty(n)

    def state_valid(state) -> bool:  # type: ignore[no-untyped-def]
        for i in range(n):
            buf[i] = state[i]
        return bool(is_valid(buf))

    ss.setStateValidityChecker(state_valid)
    si = ss.getSpaceInformation()
    validator = None
    if motion_valid is not None:
        check_motion = motion_valid

        class _Motion(ob.MotionValidator):  # type: ignore[misc, name-defined]
            def checkMotion(self, s1, s2) -> bool:  # type: ignore[no-untyped-def]
                for i in range(n):
                    buf[i] = s1[i]
                    buf2[i] = s2[i]
                return bool(check_motion(buf, buf2))

        validator = _Motion(si)
        si.setMotionValidator(validator)

    s = space.allocState()
    s[0:n] = start.tolist()
    ss.setStartState(s)
    goal_states = ob.GoalStates(si)
    ss.setGoal(goal_states)
    if planner in OPTIMAL:
        objective = ob.PathLengthOptimizationObjective(si)
        if stop_at_first:
            objective.setCostThreshold(ob.Cost(math.inf))
        ss.setOptimizationObjective(objective)
    algo = getattr(og, PLANNERS[planner])(si)
    ss.setPlanner(algo)
    scratch = space.allocState()
    for k, g in enumerate(G):
        st = space.allocState()
        st[0:n] = g.tolist()
        goal_states.addState(st)
        if planner == "prm_star":
            # Hand the k-th goal to PRM* on this thread (see the module docstring): GoalStates
            # samples round-robin, so advance its cursor to the new state, then let a zero-time
            # solve add it as a milestone. Afterwards PRM*'s solution thread finds no goal
            # state it still has to add, and never calls back into Python.
            for _ in range(k):
                goal_states.sampleGoal(scratch)
            ss.solve(ob.plannerAlwaysTerminatingCondition())
    t_solve = time.perf_counter()
    status = ss.solve(float(time_limit_s))
    solve_ms = (time.perf_counter() - t_solve) * 1e3
    stats: dict[str, Any] = {}
    if planner == "prm_star":
        stats["milestones"] = int(algo.milestoneCount())
    elif planner == "rrt_star":
        stats["iterations"] = int(algo.numIterations())
    if not ss.haveExactSolutionPath():
        return fail(
            f"{PLANNERS[planner]} found no exact solution within {time_limit_s * 1e3:.0f} ms",
            str(status),
            solve_ms,
            **stats,
        )
    if simplify_s is not None and simplify_s > 0.0:
        ss.simplifySolution(float(simplify_s))
    path = np.array([[st[i] for i in range(n)] for st in ss.getSolutionPath().getStates()])
    dist = np.abs(G - path[-1]).max(axis=1)
    goal_index = int(np.argmin(dist))
    if dist[goal_index] > 1e-9 or np.abs(path[0] - start).max() > 1e-9:
        return fail(
            "the solution path does not run from the start to a goal state", str(status), solve_ms, **stats
        )
    path.setflags(write=False)
    return PlanResult(True, path, planner, str(status), elapsed(), solve_ms, goal_index, None, stats)
