"""The hybrid planner: A* paths, OMRM, sessions and batch plans (see :mod:`planner.hybrid`)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from planner import astar, fallback, omrm, rrt
from planner import kinematics as K
from planner.astar import GridSpec, PathResult
from planner.database import ConfigurationDatabase
from planner.errors import InvalidInput, PlannerError, UnreachableTarget
from planner.obstacles import Obstacle, make_obstacle
from planner.robot import RobotModel

from .context import PlanningContext
from .options import HybridOptions
from .results import PlanResult
from .session import Session
from .workspace import workspace_grid

log = logging.getLogger(__name__)

# The paper's simulation set-up (paper-sim-1): a start, a goal and a box that forces a reconfiguration.
WARM_UP_Q = np.array([3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0])
WARM_UP_GOAL = np.array([0.45, 0.25, 0.25])


class HybridPlanner:
    """Robot, database, grid and options: everything a plan needs that does not change.

    Args:
        robot: the robot model.
        database: the configuration database for ``robot``.
        grid: placement and resolution of the A* grid in the base frame (default: the robot's whole
            workspace at 0.02 m, :func:`workspace_grid`).
        options: planner settings.
    """

    def __init__(
        self,
        robot: RobotModel,
        database: ConfigurationDatabase,
        grid: GridSpec | None = None,
        options: HybridOptions | None = None,
    ) -> None:
        if database.robot.kinematics_hash != robot.kinematics_hash:
            raise InvalidInput(f"database was built for robot {database.robot.name!r}, not {robot.name!r}")
        self.robot = robot
        self.database = database
        self.grid = grid or workspace_grid(robot)
        self.options = options or HybridOptions()

    # --- single queries (the service's /path and /reconfigure) -----------------------------
    def inflation(self, options: HybridOptions | None = None) -> float:
        """How far A* inflates every obstacle [m] (:attr:`HybridOptions.inflation`)."""
        return (options or self.options).inflation

    def path(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        obstacles: Sequence[Obstacle],
        options: HybridOptions | None = None,
    ) -> PathResult:
        """A* tool path from ``start`` (3,) to ``goal`` (3,) [m] around ``obstacles``."""
        o = options or self.options
        occ = astar.occupancy(self.grid, obstacles, self.inflation(o))
        return astar.plan_path(self.grid, occ, start, goal, shortcut=o.shortcut)

    def reconfigure(
        self,
        q: np.ndarray,
        target: np.ndarray,
        obstacles: Sequence[Obstacle],
        options: omrm.OMRMOptions | None = None,
    ) -> omrm.OMRMResult:
        """OMRM for one waypoint: the free candidate for ``target`` nearest to ``q``."""
        return omrm.reconfigure(self.database, q, target, obstacles, options or self.options.omrm)

    def reconfigure_or_plan(
        self,
        q: np.ndarray,
        target: np.ndarray,
        obstacles: Sequence[Obstacle],
        options: omrm.OMRMOptions | None = None,
    ) -> fallback.Reconfiguration:
        """OMRM for ``target`` (3,) [m] from ``q`` (6,) [rad]; when a latency bound ends its search,
        RRT-Connect to the nearest free candidates within ``options.fallback_time_s``."""
        return fallback.reconfigure_or_plan(
            self.database,
            q,
            target,
            obstacles,
            options or self.options.omrm,
            time_limit_s=self.options.fallback_time_s,
        )

    def start_configuration(self, position: np.ndarray, obstacles: Sequence[Obstacle] = ()) -> np.ndarray:
        """A free configuration reaching ``position`` (3,) [m], nearest to the robot's home pose."""
        res = omrm.reconfigure(
            self.database,
            self.robot.home_q,
            position,
            obstacles,
            replace(self.options.omrm, transition_check=False),
        )
        if not res.ok or res.q is None:
            raise PlannerError(
                f"no free configuration reaches the start position {np.round(position, 4).tolist()}: {res.reason}"
            )
        return res.q

    # --- checks of a request before a task or a plan starts ---------------------------------
    def check_joint_limits(self, q: object, name: str = "q") -> np.ndarray:
        """``q`` (6,) [rad] as an array, checked against the joint limits.

        Raises:
            InvalidInput: not 6 finite angles, or a joint outside its limits (the message names it and its range).
        """
        r = self.robot
        arr = np.asarray(q, dtype=np.float64).reshape(-1)
        if arr.shape != (r.n_joints,) or not np.all(np.isfinite(arr)):
            raise InvalidInput(f"{name} must be {r.n_joints} finite joint angles [rad]; got {arr.tolist()}")
        outside = np.flatnonzero((arr < r.lower) | (arr > r.upper))
        if outside.size:
            i = int(outside[0])
            raise InvalidInput(
                f"{name}[{i}] = {arr[i]} rad is outside [{r.lower[i]:.4f}, {r.upper[i]:.4f}] rad"
            )
        return arr

    def check_reachable(self, position: np.ndarray, name: str = "goal") -> None:
        """Raise :class:`UnreachableTarget` when no stored configuration reaches ``position`` (3,) [m]."""
        candidates = self.database.query(position)
        if len(candidates) == 0:
            raise UnreachableTarget(
                f"{name} {np.round(position, 4).tolist()} m is out of the robot's reach: {candidates.reason}"
            )

    def check_goal(
        self,
        start_q: np.ndarray,
        goal: np.ndarray,
        obstacles: Sequence[Obstacle],
        options: HybridOptions | None = None,
    ) -> PathResult:
        """The A* path from ``start_q``'s (6,) [rad] tool position to ``goal`` (3,) [m] now, then the reach check.

        Raises:
            OutsideWorkspace (start or goal outside the grid), InObstacle (either in an inflated obstacle),
            NoPath, UnreachableTarget.
        """
        start = K.tool_position(self.robot, start_q)[0]
        path = self.path(start, goal, obstacles, options)
        self.check_reachable(goal)
        return path

    def check_start(
        self, q: np.ndarray, obstacles: Sequence[Obstacle], options: HybridOptions | None = None
    ) -> None:
        """Raise :class:`~planner.StartInCollision` when ``q`` (6,) [rad] is closer than the safety distance to an obstacle.

        Uses OMRM's start verification (``verify_start``), the one whole-body check of a start.
        """
        if not obstacles:
            return
        o = options or self.options
        check = omrm.OMRMOptions(
            safety_distance=o.safety_distance, verify_start=True, refine=False, transition_check=False
        )
        self.reconfigure(q, K.tool_position(self.robot, q)[0], obstacles, check)

    def warm_up(self, max_duration_s: float = 0.6, *, reverse: bool = False) -> float:
        """Run a short plan (A*, the eq. 5 step, motion checks, OMRM) once; returns its wall time [s].

        Every compiled kernel a control tick can reach is loaded afterwards. Failures are
        logged, never raised: a cold planner is slower, not wrong. ``reverse``: the same calls
        in the opposite order (OMRM's own warm-up last and reversed), for a second process that
        compiles into the same on-disk cache at the same time (``server.precompile``).
        """
        t0 = time.perf_counter()
        box = [make_obstacle("warm-up-box", "box", [0.45, 0.25, 0.4], size=[0.3, 0.1, 0.1])]
        steps = [
            lambda: omrm.warm_up(self.database, reverse=reverse),
            lambda: rrt.warm_up(self.robot),  # the fallback's compiled RRT-Connect
            lambda: self.reconfigure(WARM_UP_Q, WARM_UP_GOAL, box),
            lambda: self.plan(WARM_UP_Q, WARM_UP_GOAL, lambda t: box, max_duration_s=max_duration_s),
            # a tick whose tool point is in an inflated cell starts A* from the nearest free cell
            lambda: astar.nearest_free_cell(
                self.grid, np.zeros(self.grid.shape, dtype=bool), self.grid.origin
            ),
        ]
        try:
            for step in reversed(steps) if reverse else steps:
                step()
        except PlannerError as exc:  # e.g. a robot or grid this set-up does not fit
            log.info("planner warm-up skipped: %s", exc)
        return time.perf_counter() - t0

    # --- online and batch planning ---------------------------------------------------------
    def session(
        self,
        q_start: np.ndarray,
        goal: np.ndarray,
        options: HybridOptions | None = None,
        *,
        keep_history: bool = True,
    ) -> Session:
        """A planning session from ``q_start`` (6,) [rad] to the tool position ``goal`` (3,) [m].

        ``keep_history=False`` for sessions that run for as long as a task holds (the service):
        see :class:`Session`.
        """
        context = PlanningContext(self.robot, self.database, self.grid, options or self.options)
        return Session(context, q_start, goal, keep_history=keep_history)

    def plan(
        self,
        q_start: np.ndarray,
        goal: np.ndarray,
        obstacles_at: Callable[[float], Sequence[Obstacle]],
        *,
        dt: float = 0.02,
        max_duration_s: float = 30.0,
        options: HybridOptions | None = None,
    ) -> PlanResult:
        """Run a session against a time-varying world until the goal, a failure or the time limit.

        Args:
            q_start: (6,) start configuration [rad].
            goal: (3,) goal tool position [m].
            obstacles_at: the world at time t [s] (the obstacles a sensor would report then).
            dt: control period [s].
            max_duration_s: give up (state ``failed``) after this much simulated time [s].
        """
        session = self.session(q_start, goal, options)
        times, qs, tools = [0.0], [session.q.copy()], [session.tool()]
        t = 0.0
        while t < max_duration_s and session.state not in ("goal_reached", "failed"):
            t += dt
            r = session.step(obstacles_at(t), dt, t=t)
            times.append(t)
            qs.append(r.q.copy())
            tools.append(r.tool)
        if session.state not in ("goal_reached", "failed"):
            session.finish(f"goal not reached within {max_duration_s} s")
        return PlanResult(
            times=np.array(times),
            q=np.array(qs),
            tool=np.array(tools),
            events=tuple(session.events),
            reached_goal=session.state == "goal_reached",
            final_state=session.state,
            astar_ms=np.array(session.astar_ms),
            omrm_ms=np.array(session.omrm_ms),
            tracking_error=np.array(session.tracking_error),
            waypoints=session.waypoints.copy() if session.waypoints is not None else np.zeros((0, 3)),
            slowed_ticks=session.slowed_ticks,
            reconfigurations_avoided=session.reconfigurations_avoided,
            returns_deferred=session.returns_deferred,
        )
