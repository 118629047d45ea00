"""Live state shared by the control loop (writer), ``/ws/state`` and the viewer (readers).

:class:`RobotState` holds what the robot is doing: joint angles, the current A* path, the task
state, the last planning timings and a ring of recent events (:class:`planner.Event`, numbered
from 1 and stamped with the monotonic clock). :class:`OperatorInputs` holds what
a person set in the viewer (goal, safety distance). Both are thread-safe; readers take
immutable snapshots. ``seq`` / ``path_version`` let readers skip work when nothing changed.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from planner import Event, InvalidInput, RobotModel, tool_position

# idle: no task yet; running / holding (no safe motion now, or a stale feed): a task is active;
# done (goal reached), failed, stopped (DELETE /tasks/{id}): the last task ended.
TaskState = Literal["idle", "running", "holding", "done", "failed", "stopped"]
TASK_STATES: tuple[str, ...] = ("idle", "running", "holding", "done", "failed", "stopped")


def _frozen(a: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise InvalidInput(f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput("values must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True)
class StateSnapshot:
    seq: int
    t: float  # monotonic time of the last change [s]
    q: np.ndarray  # (n,) [rad]
    tool_position: np.ndarray  # (3,) [m]
    task_state: TaskState
    task_id: str | None
    progress: float | None  # [0, 1] of the active or last task
    path: np.ndarray | None  # (M, 3) [m] A* waypoints
    path_version: int
    start: np.ndarray | None  # (3,) [m]
    goal: np.ndarray | None  # (3,) [m]
    astar_ms: float | None
    omrm_ms: float | None
    clearance_m: float | None
    events: tuple[Event, ...]  # the most recent, oldest first


class RobotState:
    """The robot's current state; the control loop is its only regular writer."""

    def __init__(self, robot: RobotModel, q0: object = None, *, max_events: int = 64):
        """Start at ``q0`` (n,) [rad] (default: ``robot.home_q``), idle, keeping the last ``max_events`` events."""
        self._robot = robot
        self._lock = threading.Lock()
        self._events: deque[Event] = deque(maxlen=max_events)
        self._next_event = 1
        q = _frozen(robot.home_q if q0 is None else q0, (robot.n_joints,))
        self._snap = StateSnapshot(
            seq=0,
            t=time.monotonic(),
            q=q,
            tool_position=_frozen(tool_position(robot, q)[0]),
            task_state="idle",
            task_id=None,
            progress=None,
            path=None,
            path_version=0,
            start=None,
            goal=None,
            astar_ms=None,
            omrm_ms=None,
            clearance_m=None,
            events=(),
        )

    def snapshot(self) -> StateSnapshot:
        return self._snap

    def _update(self, **changes: Any) -> StateSnapshot:
        with self._lock:
            self._snap = replace(self._snap, seq=self._snap.seq + 1, t=time.monotonic(), **changes)
            return self._snap

    def set_q(self, q: object) -> StateSnapshot:
        """Set the measured joint angles (n,) [rad]; a no-op when they did not change."""
        arr = _frozen(q, (self._robot.n_joints,))
        if np.array_equal(arr, self._snap.q):
            return self._snap
        return self._update(q=arr, tool_position=_frozen(tool_position(self._robot, arr)[0]))

    def set_path(
        self, waypoints: object | None, *, start: object = None, goal: object = None
    ) -> StateSnapshot:
        """Set (or clear with ``None``) the A* path (M, 3) [m] and its start and goal (3,) [m]."""
        path = None if waypoints is None else _frozen(np.asarray(waypoints, dtype=float).reshape(-1, 3))
        return self._update(
            path=path,
            path_version=self._snap.path_version + 1,
            start=None if start is None else _frozen(start, (3,)),
            goal=None if goal is None else _frozen(goal, (3,)),
        )

    def set_task_state(self, state: TaskState, message: str = "") -> StateSnapshot:
        if state not in TASK_STATES:
            raise InvalidInput(f"task state must be one of {', '.join(TASK_STATES)}; got {state!r}")
        if message:
            self.record("task", message, {"state": state})
        return self._update(task_state=state)

    def set_task(self, task_id: str | None, state: TaskState, progress: float | None = None) -> StateSnapshot:
        """Set the active (or last) task's id, state and progress in [0, 1], without an event."""
        if state not in TASK_STATES:
            raise InvalidInput(f"task state must be one of {', '.join(TASK_STATES)}; got {state!r}")
        s = self._snap
        if (s.task_id, s.task_state, s.progress) == (task_id, state, progress):
            return s
        return self._update(task_id=task_id, task_state=state, progress=progress)

    def set_timings(
        self, *, astar_ms: float | None = None, omrm_ms: float | None = None, clearance_m: float | None = None
    ) -> StateSnapshot:
        """Record the latest planning timings [ms] and clearance [m]; ``None`` keeps a value."""
        s = self._snap
        return self._update(
            astar_ms=s.astar_ms if astar_ms is None else float(astar_ms),
            omrm_ms=s.omrm_ms if omrm_ms is None else float(omrm_ms),
            clearance_m=s.clearance_m if clearance_m is None else float(clearance_m),
        )

    def record(
        self,
        kind: str,
        message: str,
        data: dict[str, Any] | None = None,
        *,
        step: int = 0,
        time_ms: float = 0.0,
    ) -> Event:
        """Append an event, numbered and stamped with the monotonic clock [s].

        The ring keeps the most recent ``max_events``; ``step`` and ``time_ms`` [ms] are those of
        the planner event it relays (0 for the service's own).
        """
        with self._lock:
            event = Event(kind, time.monotonic(), step, message, time_ms, data or {}, self._next_event)
            self._next_event += 1
            self._events.append(event)
            self._snap = replace(self._snap, seq=self._snap.seq + 1, t=event.t, events=tuple(self._events))
            return event

    def record_reconfiguration(
        self,
        q_old: object,
        q_new: object,
        links: tuple[str, ...] = (),
        *,
        message: str | None = None,
        data: dict[str, Any] | None = None,
        step: int = 0,
        time_ms: float = 0.0,
    ) -> Event:
        """Tell the readers (the viewer flashes it) that OMRM switched from ``q_old`` to ``q_new`` (n,) [rad].

        The event's kind is ``reconfigure``; its data holds ``q_old``, ``q_new`` and ``links``.
        """
        a, b = _frozen(q_old, (self._robot.n_joints,)), _frozen(q_new, (self._robot.n_joints,))
        body = {**(data or {}), "q_old": a.tolist(), "q_new": b.tolist(), "links": list(links)}
        text = message or f"reconfigured ({', '.join(links) or 'whole arm'})"
        return self.record("reconfigure", text, body, step=step, time_ms=time_ms)


class OperatorInputs:
    """Values a person sets in the viewer: the goal gizmo and the safety distance of the next task."""

    def __init__(self, safety_distance_m: float, *, goal: object = None):
        self._lock = threading.Lock()
        self._safety = float(safety_distance_m)
        self._goal: np.ndarray | None = None if goal is None else _frozen(goal, (3,))

    @property
    def safety_distance_m(self) -> float:
        return self._safety

    @safety_distance_m.setter
    def safety_distance_m(self, value: float) -> None:
        v = float(value)
        if not (np.isfinite(v) and 0.0 <= v <= 0.5):
            raise InvalidInput(f"safety distance must be in [0, 0.5] m; got {value!r}")
        with self._lock:
            self._safety = v

    @property
    def goal(self) -> np.ndarray | None:
        """Goal tool position (3,) [m] in the base frame, or ``None`` when none was set."""
        return self._goal

    @goal.setter
    def goal(self, value: object) -> None:
        with self._lock:
            self._goal = None if value is None else _frozen(value, (3,))
