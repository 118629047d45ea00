"""Online tasks: the hybrid planner's :class:`~planner.Session` driving the arm from the control loop.

A :class:`Task` is what ``/tasks`` shows: its state, progress and events (thread-safe: the
control thread writes, request handlers read :meth:`Task.public`). A :class:`TaskController`
is the control loop's :class:`~server.live.control.Controller` for one task: every tick it steps the
session against the newest world snapshot and returns the commanded configuration (the session
bounds joint and tool speed and never commands a motion it has not checked against those
obstacles). It also writes the path, timings, task state and reconfigurations into
:class:`~server.live.state.RobotState`, so ``/ws/state`` and the viewer show them.

After the loop halted the arm for a stale feed, the measured configuration can lag the one the
session last commanded, and the world has moved on: the next tick starts a new session from the
measured configuration (event ``resync``), which re-plans A* from where the tool really is.

:class:`TaskManager` runs one task at a time per arm (a second one while one is active:
:class:`TaskConflict`, 409) and keeps the last few for ``GET /tasks/{id}``.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import Counter, OrderedDict, deque
from dataclasses import replace
from typing import Any

import numpy as np

from planner import Event, HybridOptions, HybridPlanner, InvalidInput, Session, StepResult, tool_position
from server.errors import StartMismatch, TaskConflict, UnknownTask
from server.live.control import ControlLoop
from server.live.driver import Driver
from server.live.state import OperatorInputs, RobotState, TaskState
from server.live.world import World, WorldSnapshot
from server.settings import MIN_SAFETY_DISTANCE_M

ACTIVE = ("running", "holding")
MAX_TASK_EVENTS = 200
KEEP_TASKS = 32
TIMING_WINDOW = 4096  # planning times a task keeps for its median (its count and max cover all)
START_TOLERANCE_RAD = 0.01  # a real arm must be this close to a requested q_start


log = logging.getLogger(__name__)


class Timings:
    """Planning times [ms] of a task that may run for hours: the count and max of all, the recent window kept.

    A task's session adds one per A* run or OMRM call (up to one per tick); memory stays bounded
    by ``window`` however long the task runs.
    """

    def __init__(self, window: int = TIMING_WINDOW):
        self.count = 0
        self.max: float | None = None
        self.recent: deque[float] = deque(maxlen=window)

    def extend(self, values: list[float]) -> None:
        if not values:
            return
        self.count += len(values)
        top = max(values)
        self.max = top if self.max is None else max(self.max, top)
        self.recent.extend(values)

    def summary(self) -> dict[str, Any]:
        """``TimingSummary``: the count and max of all, the median of the last ``window``."""
        if not self.count:
            return {"count": 0, "median": None, "max": None}
        return {"count": self.count, "median": float(np.median(self.recent)), "max": self.max}


class Task:
    """One task's public record; :class:`TaskController` is its only writer."""

    def __init__(self, goal: np.ndarray, q_start: np.ndarray, options: HybridOptions, tool: np.ndarray):
        self.id = uuid.uuid4().hex[:12]
        self.goal, self.q_start, self.options = goal, q_start, options
        self.t0 = time.monotonic()
        self._lock = threading.Lock()
        self.state: TaskState = "running"
        self.reason: str | None = None
        self.ended: float | None = None
        self.tool = tool
        self.path: np.ndarray | None = None
        self.progress = 0.0
        self.travelled = 0.0
        self.min_clearance: float | None = None
        self.astar_ms = Timings()
        self.omrm_ms = Timings()
        self.counts: Counter[str] = Counter()
        self.events: deque[Event] = deque(maxlen=MAX_TASK_EVENTS)
        self._next_event = 1

    @property
    def active(self) -> bool:
        return self.state in ACTIVE

    def add_event(
        self,
        kind: str,
        detail: str,
        *,
        t: float | None = None,
        time_ms: float = 0.0,
        data: dict | None = None,
    ) -> Event:
        """Keep a service event at ``t`` [s] since the start (default: now)."""
        when = time.monotonic() - self.t0 if t is None else t
        return self.keep(Event(kind, when, 0, detail, time_ms, data or {}))

    def keep(self, event: Event) -> Event:
        """Number ``event`` in this task's stream and keep it (the last ``MAX_TASK_EVENTS``; all are counted)."""
        with self._lock:
            e = replace(event, id=self._next_event)
            self._next_event += 1
            self.events.append(e)
            self.counts[e.kind] += 1
        return e

    def set_state(self, state: TaskState, reason: str | None = None) -> bool:
        """Change the state; False when the task has already ended (an ended task stays ended)."""
        with self._lock:
            if not self.active:
                return False
            self.state = state
            self.reason = reason
            if state not in ACTIVE:
                self.ended = time.monotonic()
            return True

    def public(self) -> dict[str, Any]:
        """The fields of ``TaskPublic`` (events as :class:`planner.Event`, the schema reads their attributes)."""
        with self._lock:
            end = self.ended if self.ended is not None else time.monotonic()
            return {
                "id": self.id,
                "state": self.state,
                "reason": self.reason,
                "goal": self.goal.tolist(),
                "q_start": self.q_start.tolist(),
                "safety_distance_m": self.options.safety_distance,
                "mode": self.options.mode,
                "elapsed_s": end - self.t0,
                "progress": self.progress,
                "distance_to_goal_m": float(np.linalg.norm(self.tool - self.goal)),
                "tool_position": self.tool.tolist(),
                "path": None if self.path is None else self.path.tolist(),
                "counts": dict(self.counts),
                "astar_ms": self.astar_ms.summary(),
                "omrm_ms": self.omrm_ms.summary(),
                "min_clearance_m": self.min_clearance,
                "events": list(self.events),
            }


def _remaining(path: np.ndarray) -> np.ndarray:
    """rem[i]: polyline length from ``path[i]`` to the end [m]."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])


class TaskController:
    """The control loop's controller for one task (ticks in the control thread only)."""

    def __init__(self, task: Task, planner: HybridPlanner, state: RobotState, period_s: float):
        self.task, self.planner, self.state, self.period = task, planner, state, period_s
        self._session: Session | None = None
        self._resync = False
        self._last: float | None = None
        self._path: np.ndarray | None = None
        self._rem: np.ndarray | None = None

    @property
    def finished(self) -> bool:
        """The task ended: the control loop detaches this controller."""
        return not self.task.active

    # --- control loop hooks ----------------------------------------------------------------

    def tick(self, now: float, q: np.ndarray, world: WorldSnapshot) -> np.ndarray | None:
        task = self.task
        if not task.active:
            return None
        if self._session is None or self._resync:
            if self._resync:
                task.add_event("resync", "re-planning from the measured configuration")
            self._session = self.planner.session(q, task.goal, task.options, keep_history=False)
            self._resync = False
            self._last = now - self.period
        assert self._last is not None
        dt = min(max(now - self._last, 1e-4), 5.0 * self.period)
        self._last = now
        result = self._session.step(world.obstacles, dt, t=now - task.t0)
        self._publish(result)
        if result.state == "goal_reached":
            self._end("done", None)
            return result.q
        if result.state == "failed":
            failed = [e.detail for e in result.events if e.kind == "failed"]
            self._end("failed", failed[-1] if failed else "the planner gave up")
            return None
        holding = result.state == "holding"
        reason = self._session.hold_reason if holding else None
        if task.set_state("holding" if holding else "running", reason):
            self.state.set_task(task.id, task.state, task.progress)
        return result.q

    def on_halt(self, now: float, reason: str) -> None:
        """The loop halted the arm (stale feed): hold, and re-plan from the arm when it resumes."""
        self._resync = True
        if self.task.set_state("holding", reason):
            self.task.add_event("feed_stale", reason)
            self.state.set_task(self.task.id, "holding", self.task.progress)

    def on_error(self, exc: BaseException) -> None:
        self._end("failed", f"controller error: {type(exc).__name__}: {exc}")

    # --- bookkeeping -------------------------------------------------------------------------

    def _end(self, state: TaskState, reason: str | None) -> None:
        if self.task.set_state(state, reason):
            self.state.set_task(self.task.id, state, self.task.progress)

    def _publish(self, r: StepResult) -> None:
        task, session = self.task, self._session
        assert session is not None
        for e in r.events:
            self._event(e)
        new_astar, new_omrm = session.take_timings()
        if session.waypoints is not None and session.waypoints is not self._path:
            self._path = session.waypoints
            self._rem = _remaining(self._path)
            self.state.set_path(self._path, start=self._path[0], goal=task.goal)
        clearance = float(r.clearance) if np.isfinite(r.clearance) else None
        progress = self._progress(r)
        with task._lock:
            task.astar_ms.extend(new_astar)
            task.omrm_ms.extend(new_omrm)
            task.path = self._path
            task.tool = r.tool
            task.progress = progress
            if clearance is not None:
                task.min_clearance = (
                    clearance if task.min_clearance is None else min(task.min_clearance, clearance)
                )
        self.state.set_timings(
            astar_ms=new_astar[-1] if new_astar else None,
            omrm_ms=new_omrm[-1] if new_omrm else None,
            clearance_m=clearance,
        )
        self.state.set_task(task.id, task.state, progress)

    def _progress(self, r: StepResult) -> float:
        task = self.task
        task.travelled += float(np.linalg.norm(r.tool - task.tool))
        if r.state == "goal_reached":
            return 1.0
        remaining = float(np.linalg.norm(r.tool - task.goal))
        if self._path is not None and self._rem is not None and r.waypoint is not None:
            hits = np.flatnonzero(np.all(self._path == r.waypoint, axis=1))
            if hits.size:
                remaining = float(np.linalg.norm(r.tool - r.waypoint) + self._rem[hits[-1]])
        total = task.travelled + remaining
        return float(np.clip(task.travelled / total, 0.0, 1.0)) if total > 0 else 1.0

    def _event(self, e: Event) -> None:
        data: dict[str, Any] = {"task": self.task.id, "step": e.step, "time_ms": e.time_ms}
        data.update({k: v for k, v in e.data.items() if k not in ("q_old", "q_new")})
        self.task.keep(e)
        if e.kind == "reconfigure" and "q_old" in e.data and "q_new" in e.data:
            self.state.record_reconfiguration(
                e.data["q_old"], e.data["q_new"], message=e.detail, data=data, step=e.step, time_ms=e.time_ms
            )
        else:
            self.state.record(e.kind, e.detail, data, step=e.step, time_ms=e.time_ms)


class TaskManager:
    """Starts, tracks and stops tasks on one arm, one at a time.

    Every task starts through :meth:`start`, which refuses a safety distance below
    ``min_safety_distance_m`` [m] (the safety floor) before anything else is checked or moved.
    """

    def __init__(
        self,
        planner: HybridPlanner,
        control: ControlLoop,
        driver: Driver,
        state: RobotState,
        world: World,
        operator: OperatorInputs,
        *,
        min_safety_distance_m: float = MIN_SAFETY_DISTANCE_M,
    ):
        self.planner, self.control, self.driver = planner, control, driver
        self.state, self.world, self.operator = state, world, operator
        self.min_safety_distance_m = float(min_safety_distance_m)
        self._lock = threading.Lock()
        self._tasks: OrderedDict[str, Task] = OrderedDict()
        self._active: Task | None = None

    @property
    def active(self) -> Task | None:
        t = self._active
        return t if t is not None and t.active else None

    def start(
        self,
        goal: object,
        q_start: object | None = None,
        *,
        safety_distance: float | None = None,
        max_joint_speed: float | None = None,
        max_tool_speed: float | None = None,
        mode: str | None = None,
    ) -> Task:
        """Check the request against the live world and hand the arm to a new task.

        Args:
            goal: (3,) tool goal [m].
            q_start: (6,) [rad]; the simulated arm is moved there first, a real arm must be there.
            safety_distance: [m]; default: the operator's (viewer slider / service setting).

        Raises:
            InvalidInput: the safety distance is below the floor (:meth:`check_safety_floor`).
            TaskConflict: a task is active.
            StartMismatch: a real arm is not at ``q_start``.
            InvalidInput, OutsideGrid, UnreachableTarget, NoPath, StartInCollision: the planner's
                request checks (``HybridPlanner.check_joint_limits``, ``check_start``, ``check_goal``).
        """
        safety = self.operator.safety_distance_m if safety_distance is None else safety_distance
        self.check_safety_floor(safety)
        g = np.asarray(goal, dtype=np.float64).reshape(3)
        options = self.planner.options.with_request(
            safety_distance=safety,
            max_joint_speed=max_joint_speed,
            max_tool_speed=max_tool_speed,
            mode=mode,
        )
        with self._lock:
            if self.active is not None:
                raise TaskConflict(self.active.id)
            q_now = self.driver.read()
            q0 = q_now if q_start is None else self.planner.check_joint_limits(q_start, "q_start")
            teleport = q_start is not None and not np.allclose(q0, q_now, atol=1e-9)
            if teleport and not hasattr(self.driver, "reset"):
                if np.max(np.abs(q0 - q_now)) > START_TOLERANCE_RAD:
                    raise StartMismatch(q_now, q0, START_TOLERANCE_RAD)
                teleport = False
            obstacles = self.world.snapshot().obstacles
            self.planner.check_start(q0, obstacles, options)
            self.planner.check_goal(q0, g, obstacles, options)
            if teleport:
                self.control.set_controller(None)
                self.driver.reset(q0)  # type: ignore[attr-defined]
                self.state.set_q(q0)
            task = Task(g, q0, options, tool_position(self.planner.robot, q0)[0])
            task.add_event(
                "started",
                f"goal {np.round(g, 4).tolist()} m, safety distance {options.safety_distance:g} m, "
                f"{options.mode} mode" + (" (simulated arm moved to q_start)" if teleport else ""),
                t=0.0,
            )
            if self.control.feed_stale:
                task.set_state("holding", "waiting for a fresh obstacle feed")
            self._remember(task)
            self._active = task
            self.state.set_path(None, goal=g)
            self.state.set_task(task.id, task.state, 0.0)
            self.state.record("task", f"task {task.id} started", {"task": task.id, "goal": g.tolist()})
            self.control.set_controller(TaskController(task, self.planner, self.state, self.control.period))
            return task

    def check_safety_floor(self, safety_distance: float) -> None:
        """Refuse a safety distance [m] below ``min_safety_distance_m`` (or not a number).

        Raises:
            InvalidInput: names the floor and the allowed range.
        """
        floor = self.min_safety_distance_m
        if not float(safety_distance) >= floor:
            raise InvalidInput(
                f"safety distance {float(safety_distance):g} m is below the safety floor of {floor:g} m "
                f"(setting min_safety_distance_m); allowed: {floor:g} m or more"
            )

    def _remember(self, task: Task) -> None:
        self._tasks[task.id] = task
        while len(self._tasks) > KEEP_TASKS:
            self._tasks.popitem(last=False)

    def get(self, task_id: str) -> Task:
        """Raises :class:`UnknownTask`."""
        task = self._tasks.get(task_id)
        if task is None:
            raise UnknownTask(task_id, list(self._tasks), KEEP_TASKS)
        return task

    def list(self) -> list[Task]:
        return list(self._tasks.values())

    def stop(self, task_id: str) -> Task:
        """Stop a task: the arm halts where it is and holds. Stopping an ended task changes nothing.

        Raises:
            UnknownTask: no task with that id.
        """
        task = self.get(task_id)
        with self._lock:
            if task.active:
                self.control.set_controller(None)  # waits for a tick in progress, then halts
                if task.set_state("stopped", "stopped on request"):
                    task.add_event("stopped", "stopped on request: the arm holds")
                    self.state.set_task(task.id, "stopped", task.progress)
                    self.state.record("task", f"task {task.id} stopped", {"task": task.id})
        return task

    def stop_active(self) -> Task | None:
        task = self.active
        return None if task is None else self.stop(task.id)

    def close(self) -> None:
        """At shutdown: stop the active task (the arm halts and holds), and say so in the log."""
        task = self.active
        if task is not None:
            self.stop(task.id)
            log.warning("shutdown during task %s: task stopped, arm halted and holding", task.id)
