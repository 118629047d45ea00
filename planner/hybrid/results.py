"""What the hybrid planner reports: the one event type, a control tick's result, a whole run's result.

:class:`Event` is the one event type of the project: the planner emits it, the service keeps
and streams it, the viewer shows it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EVENT_KINDS = (
    "replan", "reconfigure", "return", "fallback", "hold", "resume", "slow", "goal_reached", "failed",
)  # fmt: skip


@dataclass(frozen=True)
class Event:
    """Something the planner decided, or the service noticed, with when [s] and how long it took [ms].

    Attributes:
        kind: what happened (the planner's kinds: :data:`EVENT_KINDS`; the service adds its own).
        t: when [s], on its stream's clock: a run's (simulated) time, a task's time since it
            started, or the monotonic clock in the service's state stream.
        step: the planner's step (waypoints reached so far) when it happened; 0 outside a run.
        detail: what a person reads.
        time_ms: compute time of the decision [ms].
        data: JSON-ready details (e.g. ``q_old`` and ``q_new`` (6,) [rad] of a reconfiguration).
        id: position in the stream that keeps the event, from 1; 0: not kept in one.
    """

    kind: str
    t: float
    step: int
    detail: str = ""
    time_ms: float = 0.0
    data: dict = field(default_factory=dict)
    id: int = 0

    @property
    def message(self) -> str:
        """``detail``, under the name the service's ``/ws/state`` events use."""
        return self.detail


@dataclass(frozen=True)
class StepResult:
    """One control tick: the commanded configuration and what happened."""

    q: np.ndarray  # (6,) [rad] commanded at the end of the tick
    tool: np.ndarray  # (3,) [m]
    state: str  # running | holding | goal_reached | failed
    events: tuple[Event, ...]
    waypoint: np.ndarray | None  # (3,) the current target waypoint x_k [m]
    clearance: float  # conservative lower bound on the body-obstacle distance [m]
    speed_scale: float = 1.0  # fraction of the nominal motion commanded this tick (adaptive mode)


@dataclass(frozen=True)
class PlanResult:
    """A whole run: the executed joint trajectory and its events."""

    times: np.ndarray  # (T,) [s]
    q: np.ndarray  # (T, 6) [rad]
    tool: np.ndarray  # (T, 3) [m]
    events: tuple[Event, ...]
    reached_goal: bool
    final_state: str
    astar_ms: np.ndarray  # (R,) A* times [ms]
    omrm_ms: np.ndarray  # (O,) OMRM times [ms]
    tracking_error: np.ndarray  # (S,) |F(theta_k) - x_k| at each reached waypoint [m]
    waypoints: np.ndarray  # (W, 3) the last A* path [m]
    slowed_ticks: int = 0  # ticks whose motion the adaptive mode's speed limit scaled down
    reconfigurations_avoided: int = 0  # single-threshold triggers the adaptive mode's band absorbed
    returns_deferred: int = 0  # waypoints where the nominal solution was free but inside the band

    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)
