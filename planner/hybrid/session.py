"""One step-by-step run of the hybrid planner (:class:`Session`; see :mod:`planner.hybrid`)."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence

import numpy as np

from planner import astar, collision
from planner import kinematics as K
from planner.errors import InvalidInput, NoPath, OutsideGrid
from planner.obstacles import Obstacle
from planner.safety import adaptive

from . import tracking
from .context import PlanningContext
from .monitor import SeparationMonitor
from .policy import Decision, Policy
from .results import Event, StepResult
from .tracking import MotionChecks


def _world_key(obstacles: Sequence[Obstacle]) -> tuple:
    """A value that changes whenever any obstacle's shape or pose changes."""
    return tuple(
        (o.id, o.kind, o.position.tobytes(), o.orientation.tobytes(), o.size.tobytes(), o.radius, o.length)
        for o in obstacles
    )


class Session:
    """The mutable state of one run: where the arm is, its path, its joint target, its events.

    With ``keep_history`` (the batch :meth:`HybridPlanner.plan`) the session keeps every event,
    A* and OMRM time and tracking error of the run. Without it (an online task, which may hold
    for hours) a step's events are only in its :class:`StepResult`, the planning times only
    until :meth:`take_timings` hands them out, and the last ``HISTORY`` tracking errors.

    Invariant: a motion is commanded only after it was checked in the world of the tick
    (the whole motion when it was decided, its next ``recheck_horizon_s`` when the world
    changed since); otherwise the arm holds and ``hold_reason`` says why.

    Args:
        context: the robot, database, grid and options of the run.
        q_start: (6,) start configuration [rad].
        goal: (3,) goal tool position [m].
        keep_history: keep the whole run's events and timings (see above).
    """

    HISTORY = 4096

    def __init__(
        self, context: PlanningContext, q_start: np.ndarray, goal: np.ndarray, *, keep_history: bool = True
    ) -> None:
        self.context = context
        self.options = context.options
        self.robot = context.robot
        self.q = K.as_configurations(q_start, 6, "q_start")[0].copy()
        g = np.asarray(goal, dtype=float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise InvalidInput(f"goal must be 3 finite numbers [m], got {np.asarray(goal).tolist()}")
        self.goal = g
        self.checks = MotionChecks(context)
        self.policy = Policy(context, self.checks, self.q)
        self.monitor = SeparationMonitor(context) if context.adaptive else None
        self.state = "running"
        self.keep_history = keep_history
        self._taken = (0, 0)  # astar_ms / omrm_ms entries take_timings has handed out
        self.events: list[Event] = []
        self.astar_ms: list[float] = []
        self.omrm_ms: list[float] = []
        self.tracking_error: list[float] | deque[float] = [] if keep_history else deque(maxlen=self.HISTORY)
        self.waypoints: np.ndarray | None = None  # (W, 3) current A* path [m]
        self.waypoint_index = 0  # index of the current target waypoint in self.waypoints
        self.targets: list[np.ndarray] = []  # joint targets still to reach (fallback paths have several)
        self.steps = 0  # planning steps taken (waypoints reached)
        self.steps_since_replan = 0
        self.occupied: np.ndarray | None = None  # the A* grid's occupancy of the last tick
        self.t = 0.0
        self.hold_reason: str | None = None
        self._was_holding = False  # the arm held at the end of the previous tick
        self.verified_key: tuple | None = None  # the world the current joint targets were checked in
        self.slowed_ticks = 0
        self.speed_scale = 1.0

    @property
    def k(self) -> int:
        """The old name of :attr:`waypoint_index` (tests set it)."""
        return self.waypoint_index

    @k.setter
    def k(self, value: int) -> None:
        self.waypoint_index = value

    @property
    def reconfigurations_avoided(self) -> int:
        """Single-threshold triggers the adaptive mode's band absorbed so far."""
        return self.policy.reconfigurations_avoided

    @property
    def returns_deferred(self) -> int:
        """Waypoints where the nominal solution was free but inside the band, so far."""
        return self.policy.returns_deferred

    # --- bookkeeping -----------------------------------------------------------------------
    def _emit(self, kind: str, detail: str = "", time_ms: float = 0.0, **data: object) -> Event:
        e = Event(kind=kind, t=self.t, step=self.steps, detail=detail, time_ms=time_ms, data=dict(data))
        self.events.append(e)
        return e

    def tool(self) -> np.ndarray:
        """The tool position (3,) [m] of the current configuration."""
        return K.tool_position(self.robot, self.q)[0]

    def finish(self, reason: str) -> Event:
        """End the run as ``failed`` for ``reason`` (e.g. a time limit); returns the ``failed`` event."""
        event = self._emit("failed", reason)
        self.state = "failed"
        return event

    def take_timings(self) -> tuple[list[float], list[float]]:
        """(A* times, OMRM times) [ms] since the last call; without ``keep_history`` they are then dropped."""
        seen_a, seen_o = self._taken
        astar_ms, omrm_ms = self.astar_ms[seen_a:], self.omrm_ms[seen_o:]
        if self.keep_history:
            self._taken = (len(self.astar_ms), len(self.omrm_ms))
        else:
            self.astar_ms.clear()
            self.omrm_ms.clear()
        return astar_ms, omrm_ms

    def _hold(self, reason: str) -> None:
        """Hold still. One ``hold`` event per protective stop (and per change of its cause:
        the text before the first colon), not one per tick of it."""
        cause = reason.split(":", 1)[0]
        if not self._was_holding or self.hold_reason is None or self.hold_reason.split(":", 1)[0] != cause:
            self._emit("hold", reason)
        self.state = "holding"
        self.hold_reason = reason
        self.speed_scale = 0.0

    # --- one control tick ------------------------------------------------------------------
    def step(
        self, obstacles: Sequence[Obstacle] | collision.ObstacleSet, dt: float, *, t: float | None = None
    ) -> StepResult:
        """Advance one control tick of ``dt`` [s] against the newest ``obstacles``.

        Args:
            obstacles: the sensed world now.
            dt: the tick's length [s].
            t: the time at the end of the tick [s] (default: the previous one plus ``dt``).

        Returns:
            The commanded configuration; when no safe motion exists it equals the current one
            (the arm holds) and the events say why.

        Raises:
            InvalidInput: ``dt`` is not a finite number > 0, or an obstacle is invalid.
        """
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidInput(f"dt must be > 0 [s], got {dt}")
        self.t = self.t + dt if t is None else float(t)
        n_events = len(self.events)
        world = collision.ObstacleSet.from_obstacles(obstacles)  # validated and packed once per tick
        if self.state in ("goal_reached", "failed"):
            return self._result(world, n_events)
        prior_scale, self.speed_scale = self.speed_scale, 1.0
        view = self.monitor.assess(self.q, world, dt, self.t) if self.monitor is not None else None
        checked, checked_list = (
            (view.check_world, view.check_obstacles) if view is not None else (world, list(world.obstacles))
        )
        was_holding = self.state == "holding"
        self._was_holding = was_holding
        self.state = "running"
        if self._update_path(checked_list) and self._verify_targets(checked, checked_list):
            self._execute(dt, view, prior_scale, was_holding)
        return self._result(world, n_events)

    def _update_path(self, obstacles: list[Obstacle]) -> bool:
        """Re-plan with A* when there is no path yet, the new world blocks the rest of it, or
        ``replan_every`` steps have passed; False (and hold) when A* finds no path."""
        grid = self.context.grid
        occupied = astar.occupancy(grid, obstacles, self.options.inflation)
        changed = self.occupied is None or not np.array_equal(occupied, self.occupied)
        self.occupied = occupied
        if self.waypoints is None:
            return self._replan("initial path")
        if changed and astar.first_blocked(grid, occupied, self.waypoints, self.waypoint_index) is not None:
            return self._replan("new obstacle state blocks the path")
        if not self.targets and self.steps_since_replan >= self.options.replan_every:
            return self._replan(f"periodic re-plan (every {self.options.replan_every} steps)")
        return True

    def _replan(self, why: str) -> bool:
        """A* from the current tool position to the goal. False (and hold) when there is no path.

        When the tool point itself lies in an inflated cell (a person came close to the
        gripper while the body is clear), A* starts from the nearest free cell and the path
        begins with the short move there; that move is checked like every other.
        """
        assert self.occupied is not None
        grid = self.context.grid
        t0 = time.perf_counter()
        start = self.tool()
        prefix: list[np.ndarray] = []
        try:
            inside = bool(grid.contains(start)) and self.occupied[tuple(grid.index_of(start))]
            if inside:
                near = astar.nearest_free_cell(grid, self.occupied, start)
                if near is not None and np.linalg.norm(near - start) <= 2.0 * self.options.inflation:
                    prefix, start = [self.tool()], near
            res = astar.plan_path(grid, self.occupied, start, self.goal, shortcut=self.options.shortcut)
        except (NoPath, OutsideGrid) as exc:
            self.astar_ms.append((time.perf_counter() - t0) * 1e3)
            self._hold(f"A* found no path ({why}): {exc}")
            return False
        ms = (time.perf_counter() - t0) * 1e3
        self.astar_ms.append(ms)
        self.waypoints = np.vstack([*prefix, res.waypoints]) if prefix else res.waypoints
        self.waypoint_index = 1 if len(self.waypoints) > 1 else 0
        self.targets = []
        self.steps_since_replan = 0
        self._emit("replan", why, ms, length_m=res.length_m)
        return True

    def _verify_targets(self, obstacles: collision.ObstacleSet, obstacle_list: list[Obstacle]) -> bool:
        """Make sure the committed joint targets are checked in this tick's world: decide them
        when there are none, re-check the next part of the motion when the world changed
        (and decide anew when it collides). False when the arm must hold."""
        if not self.targets:
            if not self._decide(obstacles):
                return False
            self.verified_key = _world_key(obstacle_list)
        key = _world_key(obstacle_list)
        if key == self.verified_key:
            return True
        look = tracking.lookahead(self.context, self.q, self.targets[0])
        if not self.policy.recheck(self.q, look, obstacles):
            self.targets = []
            if not self._decide(obstacles):
                return False
            self.verified_key = key  # the decision checked the new motion in full
        elif np.array_equal(look, self.targets[0]):
            self.verified_key = key
        return True

    def _decide(self, obstacles: collision.ObstacleSet) -> bool:
        """Apply the policy's decision for the current waypoint. False when the arm must hold."""
        assert self.waypoints is not None
        decision: Decision = self.policy.decide(
            self.q, self.tool(), self.waypoints, self.waypoint_index, obstacles
        )
        if decision.omrm_ms is not None:
            self.omrm_ms.append(decision.omrm_ms)
        if not decision.targets:
            self._hold(decision.detail)
            return False
        self.targets = list(decision.targets)
        self.waypoint_index = decision.waypoint_index
        if decision.kind is not None:
            self._emit(decision.kind, decision.detail, decision.time_ms, **decision.data)
        return True

    def _execute(
        self, dt: float, view: adaptive.SafetyView | None, prior_scale: float, was_holding: bool
    ) -> None:
        """Move one tick towards the first joint target (speed-limited in the adaptive mode)."""
        q_next = self._advance(dt)
        if view is not None:
            limited = self._speed_limit(q_next, dt, view, prior_scale)
            if limited is None:
                return
            q_next = limited
        if was_holding:
            self._emit("resume", "a safe motion exists again")
            self.hold_reason = None
        self.q = q_next
        if np.allclose(self.q, self.targets[0], atol=1e-9):
            self.targets.pop(0)
            if not self.targets:
                self._waypoint_reached()

    def _advance(self, dt: float) -> np.ndarray:
        """The configuration (6,) [rad] one tick of ``dt`` [s] closer to the first joint target."""
        return tracking.advance(self.context, self.q, self.targets[0], dt)

    def _speed_limit(
        self, q_next: np.ndarray, dt: float, view: adaptive.SafetyView, prior_scale: float
    ) -> np.ndarray | None:
        """Scale the tick's motion to the adaptive mode's speed limit; None when the arm must hold."""
        assert self.monitor is not None
        scale = self.monitor.speed_scale(self.q, q_next, dt, view)
        if scale < self.options.adaptive.min_speed_scale:
            self._hold("speed and separation monitoring: a person is within the protective distance")
            return None
        if scale < 1.0:
            if prior_scale >= 1.0:
                self._emit("slow", f"speed scaled to {scale:.0%} to keep the protective distance")
            self.slowed_ticks += 1
        self.speed_scale = scale
        return q_next if scale >= 1.0 else self.q + (q_next - self.q) * scale

    def _waypoint_reached(self) -> None:
        """Record the tracking error at the reached waypoint; the goal, or on to the next waypoint."""
        assert self.waypoints is not None
        tool = self.tool()
        self.tracking_error.append(float(np.linalg.norm(tool - self.waypoints[self.waypoint_index])))
        self.steps += 1
        self.steps_since_replan += 1
        if self.waypoint_index < len(self.waypoints) - 1:
            self.waypoint_index += 1
            return
        distance = np.linalg.norm(tool - self.goal)
        if distance <= max(self.options.goal_tolerance, self.context.database.header.cell_m):
            self.state = "goal_reached"
            self._emit("goal_reached", f"tool {distance * 1e3:.2f} mm from the goal")

    def _result(self, obstacles: collision.ObstacleSet, n_events: int) -> StepResult:
        """This tick's :class:`StepResult`; without ``keep_history`` the session's events are then dropped."""
        segs = K.capsule_segments(self.robot, self.q)
        clearance = (
            float(collision.min_clearance(self.robot, segs, obstacles)[0]) if obstacles else float("inf")
        )
        events = tuple(self.events[n_events:])
        if not self.keep_history:
            self.events.clear()
        waypoint = None
        if self.waypoints is not None:
            waypoint = self.waypoints[min(self.waypoint_index, len(self.waypoints) - 1)].copy()
        return StepResult(
            q=self.q.copy(),
            tool=self.tool(),
            state=self.state,
            events=events,
            waypoint=waypoint,
            clearance=clearance,
            speed_scale=self.speed_scale,
        )
