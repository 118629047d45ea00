"""The hybrid planner's options, events and results (see :mod:`planner.hybrid`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner import adaptive, omrm
from planner.errors import InvalidInput

EVENT_KINDS = (
    "replan", "reconfigure", "return", "fallback", "hold", "resume", "slow", "goal_reached", "failed",
)  # fmt: skip
MODES = ("paper", "adaptive")


@dataclass(frozen=True)
class HybridOptions:
    """Settings of the hybrid planner. Defaults reproduce the paper's set-up where it has one.

    Attributes:
        safety_distance: a body-obstacle distance below this counts as a collision [m].
        ee_clearance: extra inflation of the obstacles for A* beyond the safety distance [m]:
            the tool point's path keeps this far from every obstacle (gripper radius + margin).
        replan_every: gamma, A* re-plans the remaining path every this many planning steps
            (and at once when a new obstacle state blocks the rest of the path).
        shortcut: line-of-sight shortcutting of the grid path (off reproduces the paper).
        max_joint_speed: per-joint speed bound [rad/s] of the commanded motion.
        max_tool_speed: tool-point speed bound [m/s].
        ik_iterations: eq. 5 pseudo-inverse steps per waypoint (the paper uses one).
        goal_tolerance: the goal counts as reached within this distance [m].
        fallback_time_s: time budget of the sampling-based fallback [s].
        omrm: options of the reconfiguration step.
        recheck_horizon_s: when the world changes under a committed motion, the part of it
            the arm covers within this time [s] is re-checked before moving on.
        mode: ``"paper"`` (a fixed safety distance, as in the paper) or ``"adaptive"``
            (ISO/TS 15066 separation, predicted occupancy, speed limits and hysteresis:
            :mod:`planner.adaptive`).
        adaptive: settings of the adaptive mode.
    """

    safety_distance: float = 0.02
    ee_clearance: float = 0.05
    replan_every: int = 10
    shortcut: bool = False
    max_joint_speed: float = 1.0
    max_tool_speed: float = 0.25
    ik_iterations: int = 3
    goal_tolerance: float = 0.002
    fallback_time_s: float = 0.25
    omrm: omrm.OMRMOptions = field(default_factory=omrm.OMRMOptions)
    recheck_horizon_s: float = 0.2
    mode: str = "paper"
    adaptive: adaptive.AdaptiveOptions = field(default_factory=adaptive.AdaptiveOptions)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInput(f"mode must be one of {', '.join(MODES)}; got {self.mode!r}")
        for name in ("safety_distance", "ee_clearance", "goal_tolerance"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InvalidInput(f"{name} must be a finite number >= 0 [m], got {v}")
        for name in ("max_joint_speed", "max_tool_speed", "fallback_time_s", "recheck_horizon_s"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise InvalidInput(f"{name} must be > 0, got {v}")
        if self.replan_every < 1 or self.ik_iterations < 1:
            raise InvalidInput("replan_every and ik_iterations must be >= 1")


@dataclass(frozen=True)
class Event:
    """Something the planner decided, with when [s] and how long it took [ms]."""

    kind: str
    t: float
    step: int
    detail: str = ""
    time_ms: float = 0.0
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "t": self.t,
            "step": self.step,
            "detail": self.detail,
            "time_ms": self.time_ms,
        }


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
