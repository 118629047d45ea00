"""The hybrid planner's options (see :mod:`planner.hybrid`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from planner import omrm
from planner.errors import InvalidInput
from planner.safety import adaptive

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
            :mod:`planner.safety.adaptive`).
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

    @property
    def inflation(self) -> float:
        """How far A* inflates every obstacle [m]: ``ee_clearance + safety_distance``."""
        return self.ee_clearance + self.safety_distance

    def with_request(
        self,
        *,
        safety_distance: float | None = None,
        ee_clearance: float | None = None,
        shortcut: bool | None = None,
        max_joint_speed: float | None = None,
        max_tool_speed: float | None = None,
        mode: str | None = None,
    ) -> HybridOptions:
        """These options with a request's fields replaced (``None``: keep); the safety distance
        applies to A*, the checks and OMRM alike."""
        changes: dict[str, object] = {}
        if safety_distance is not None:
            changes["safety_distance"] = float(safety_distance)
            changes["omrm"] = replace(self.omrm, safety_distance=float(safety_distance))
        for name, value in (
            ("ee_clearance", ee_clearance),
            ("shortcut", shortcut),
            ("max_joint_speed", max_joint_speed),
            ("max_tool_speed", max_tool_speed),
            ("mode", mode),
        ):
            if value is not None:
                changes[name] = value
        return replace(self, **changes) if changes else self  # type: ignore[arg-type]
