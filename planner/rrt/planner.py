"""The Python side of the compiled RRT-Connect: inputs, attempts within a time budget, exact verification.

:func:`rrt_connect` checks the start and the goals exactly (layer (a), then FCL), runs the
compiled planner (:mod:`planner.rrt.kernel`) in attempts of growing iteration budgets (each a
fresh pair of trees and its own seed; numba code cannot read the clock, so the budget of the
next attempt is sized from the measured cost of the previous one, which grows about with
the square of the iterations: each finds neighbours by brute force), and verifies every edge
of the path it returns with the exact motion check :func:`planner.collision.motion_free`. A
path the exact check rejects is never returned: the next attempt runs instead.

The compiled edges are checked with the safety distance raised by half the motion
resolution (``pad``, see :func:`planner.collision.fast._verdict`), so every point of an
accepted edge, not only its samples, keeps the safety distance, and the exact check (which
samples elsewhere) agrees.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from planner.collision import FclChecker, ObstacleSet, check_safety, free_config, motion_free
from planner.collision.bounds import HIT_MARGIN_M, TOL_M
from planner.collision.fast import _robot_args, fast_free
from planner.errors import InvalidInput
from planner.kinematics.capsules import robot_arrays
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .kernel import OK, _rrt_connect

FIRST_ITERS = 256  # iterations of the first attempt; later ones grow fourfold within the budget
MAX_ITERS = 200_000
NODES_PER_ITER = 4  # tree capacity per iteration of an attempt (a connect adds several nodes)


@dataclass(frozen=True)
class RRTOptions:
    """Settings of :func:`rrt_connect`.

    The defaults were chosen on ``bench fallback``'s problems for the median time; more
    ``shortcut_tries`` give shorter paths for a little more time (16: about 0.4 ms more, and
    paths about 0.4 rad shorter at the median).

    Attributes:
        step_rad: longest tree edge [rad] (Euclidean in joint space).
        goal_bias: probability of sampling a goal (or the start, for the goal tree).
        shortcut_tries: random shortcuts tried on the path found.
        max_step_m: motion resolution [m]: no capsule point moves more than this between
            checked samples (the exact verification uses the same).
    """

    step_rad: float = 1.5
    goal_bias: float = 0.05
    shortcut_tries: int = 4
    max_step_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("step_rad", "max_step_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInput(f"RRTOptions.{name} must be a finite number > 0, got {v!r}")
        if not (0.0 <= self.goal_bias <= 1.0):
            raise InvalidInput(f"RRTOptions.goal_bias must be in [0, 1], got {self.goal_bias!r}")
        if not isinstance(self.shortcut_tries, int) or self.shortcut_tries < 0:
            raise InvalidInput(
                f"RRTOptions.shortcut_tries must be an integer >= 0, got {self.shortcut_tries!r}"
            )


@dataclass(frozen=True, eq=False)
class RRTResult:
    """Outcome of :func:`rrt_connect`.

    Attributes:
        ok: a path verified by the exact motion check was found.
        path: (M, 6) [rad] from the start to one of the goals (M >= 2), read-only, or None.
        reason: why ``ok`` is False (None otherwise).
        time_ms: wall time [ms] of the call.
        goal: (6,) [rad] the goal reached, or None.
        attempts: compiled attempts run; iterations: their iterations in total.
        edges, samples: motion checks and configuration verdicts the compiled code ran.
    """

    ok: bool
    path: np.ndarray | None
    reason: str | None
    time_ms: float
    goal: np.ndarray | None = None
    attempts: int = 0
    iterations: int = 0
    edges: int = 0
    samples: int = 0


def _inputs(
    robot: RobotModel, q_start: object, goals: object, time_limit_s: float
) -> tuple[np.ndarray, np.ndarray]:
    n = robot.n_joints
    start = np.asarray(q_start, dtype=np.float64)
    if start.shape != (n,) or not np.all(np.isfinite(start)):
        raise InvalidInput(f"q_start must be a finite ({n},) vector [rad]; got shape {start.shape}")
    G = np.asarray(goals, dtype=np.float64)
    if G.ndim == 1:
        G = G[None]
    if G.ndim != 2 or G.shape[1] != n or G.shape[0] == 0 or not np.all(np.isfinite(G)):
        raise InvalidInput(f"goals must be a finite (G, {n}) array with G >= 1; got shape {G.shape}")
    if not (isinstance(time_limit_s, int | float) and math.isfinite(time_limit_s) and time_limit_s > 0.0):
        raise InvalidInput(f"time_limit_s must be a finite number > 0 [s], got {time_limit_s!r}")
    return np.ascontiguousarray(start), np.ascontiguousarray(G)


def _in_bounds(robot: RobotModel, Q: np.ndarray) -> np.ndarray:
    return np.all((Q >= robot.lower) & (Q <= robot.upper), axis=-1)


def rrt_connect(
    robot: RobotModel,
    q_start: object,
    goals: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    safety: float,
    *,
    time_limit_s: float = 0.5,
    options: RRTOptions | None = None,
    checker: FclChecker | None = None,
    seed: int | None = None,
) -> RRTResult:
    """A verified joint path from ``q_start`` (6,) [rad] to any of ``goals`` (G, 6) [rad].

    Args:
        robot: the robot model (joint bounds: its limits).
        obstacles: packed obstacles (an iterable of Obstacle is packed here).
        safety: d_s >= 0 [m] for every configuration of the path.
        time_limit_s: wall-time budget [s] (an attempt already running finishes; its size is
            chosen to fit).
        options: :class:`RRTOptions`; checker: FCL scratch to reuse.
        seed: the first attempt's seed (attempt k uses seed + k); None means 0.

    Returns:
        :class:`RRTResult`; failures (start or every goal colliding, budget spent, no verified
        path) are results with a reason, not exceptions.

    Raises:
        InvalidInput: bad shapes, non-finite values, a bad safety distance or time limit.
    """
    if robot.name not in _WARM:
        warm_up(robot)
    t0 = time.perf_counter()
    opts = options if options is not None else RRTOptions()
    start, G = _inputs(robot, q_start, goals, time_limit_s)
    ob = ObstacleSet.from_obstacles(obstacles)
    d_s = check_safety(safety)
    ch = checker if checker is not None else FclChecker(robot)
    if not (_in_bounds(robot, start) and free_config(robot, start, ob, d_s, ch)):
        return RRTResult(False, None, "the start configuration collides or is out of bounds", _ms(t0))
    given = len(G)
    G = G[_in_bounds(robot, G)]
    G = np.ascontiguousarray(G[fast_free(robot, G, ob, d_s, ch, parallel=False)]) if len(G) else G
    if len(G) == 0:
        return RRTResult(
            False,
            None,
            f"none of the {given} goal configurations is free (or within the joint limits)",
            _ms(t0),
        )
    return _attempts(
        robot, start, G, ob, d_s, ch, opts, t0, t0 + float(time_limit_s), 0 if seed is None else int(seed)
    )


_WARM: set[str] = set()


def warm_up(robot: RobotModel) -> float:
    """Load (or compile) the planner's kernels with one tiny plan; returns its wall time [s].

    :func:`rrt_connect` calls it on its first use for a robot, before its clock starts, so
    that a budget is never spent compiling.
    """
    t0 = time.perf_counter()
    _WARM.add(robot.name)
    q = np.asarray(robot.home_q, dtype=np.float64)
    rrt_connect(robot, q, (q + 0.01)[None], [], 0.0, time_limit_s=60.0)
    return time.perf_counter() - t0


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def _attempts(
    robot: RobotModel,
    start: np.ndarray,
    G: np.ndarray,
    ob: ObstacleSet,
    d_s: float,
    ch: FclChecker,
    opts: RRTOptions,
    t0: float,
    deadline: float,
    seed: int,
) -> RRTResult:
    """Compiled attempts until a verified path or the deadline (see the module docstring)."""
    pad = 0.5 * opts.max_step_m
    rb = _robot_args(robot)
    lever = robot_arrays(robot).lever
    iters, total, k, last_s, last_iters = FIRST_ITERS, 0, 0, 0.0, 0
    stats = np.zeros(2, dtype=np.int64)
    reason = "no attempt fitted in the time budget"
    while True:
        left = deadline - time.perf_counter()
        if last_s > 0.0 and left > 0.0:  # brute-force neighbours: an attempt's cost grows ~ iterations^2
            iters = min(iters, int(last_iters * math.sqrt(left / last_s)))
        if left <= 0.0 or iters < 16:
            return RRTResult(False, None, reason, _ms(t0), None, k, total, int(stats[0]), int(stats[1]))
        nodes = NODES_PER_ITER * iters + len(G) + 1
        path = np.empty((2 * nodes + 4, robot.n_joints))
        ta = time.perf_counter()
        ck = (ob.packed, d_s, TOL_M, HIT_MARGIN_M, pad, lever, opts.max_step_m)
        outcome, m, used, _ = _rrt_connect(
            rb, ck, robot.lower, robot.upper, start, G, opts.step_rad, opts.goal_bias, iters, nodes,
            opts.shortcut_tries, k == 0, seed + k, path, stats,
        )  # fmt: skip
        last_s, last_iters = time.perf_counter() - ta, max(int(used), 1)
        k, total = k + 1, total + int(used)
        if outcome == OK:
            P = np.ascontiguousarray(path[:m])
            bad = next((i for i in range(m - 1)
                        if not motion_free(robot, P[i], P[i + 1], ob, d_s, opts.max_step_m, ch)[0]), None)  # fmt: skip
            if bad is None:
                P.setflags(write=False)
                goal = P[-1].copy()
                goal.setflags(write=False)
                return RRTResult(True, P, None, _ms(t0), goal, k, total, int(stats[0]), int(stats[1]))
            reason = f"edge {bad} of attempt {k}'s path failed the exact motion check"
        else:
            reason = f"RRT-Connect found no path in {total} iterations ({k} attempts, {_ms(t0):.1f} ms)"
        iters = min(4 * iters, MAX_ITERS)
