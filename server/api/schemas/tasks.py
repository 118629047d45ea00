"""Online tasks (``/tasks``), scenario replay (``/scenarios``, ``/replay``) and control-loop statistics."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field

from server.api.schemas.common import EXAMPLE_GOAL, EXAMPLE_Q, JointVector, Strict, Vec3, examples
from server.api.schemas.events import EventPublic
from server.api.schemas.planning import SafetyDistance, TimingSummary

SCENARIO_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]*$"
TaskRunState = Literal["running", "holding", "done", "failed", "stopped"]


class TaskCreate(Strict):
    model_config = examples({"goal": EXAMPLE_GOAL, "q_start": EXAMPLE_Q})

    goal: Vec3 = Field(description="goal tool position [m]")
    q_start: JointVector | None = Field(
        None,
        description="start configuration [rad]; the simulated arm is moved there first, a real arm "
        "must already be there; default: where the arm is",
    )
    safety_distance: SafetyDistance | None = Field(
        None, description="robot-obstacle clearance [m]; default: the viewer's slider (the service's setting)"
    )
    max_joint_speed: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=3.2)] | None = Field(
        None, description="[rad/s]; default: the planner's"
    )
    max_tool_speed: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=1.0)] | None = Field(
        None, description="[m/s]; default: the planner's"
    )
    mode: Literal["paper", "adaptive"] | None = Field(
        None,
        description="paper: a fixed safety distance; adaptive: ISO/TS 15066 separation towards people, "
        "predicted occupancy and speed limits; default: the planner's (paper)",
    )


class TaskPublic(BaseModel):
    id: str
    state: TaskRunState
    reason: str | None = Field(description="why the task holds, failed or stopped")
    goal: list[float] = Field(description="[m]")
    q_start: list[float] = Field(description="[rad]")
    safety_distance_m: float
    mode: str = Field(description="paper | adaptive")
    elapsed_s: float = Field(description="since the start (until the end once it ended) [s]")
    progress: float = Field(description="travelled / (travelled + remaining path), in [0, 1]")
    distance_to_goal_m: float = Field(description="straight-line tool distance to the goal [m]")
    tool_position: list[float] = Field(description="commanded tool position [m]")
    path: list[list[float]] | None = Field(description="current A* waypoints [m]")
    counts: dict[str, int] = Field(description="events per kind")
    astar_ms: TimingSummary
    omrm_ms: TimingSummary
    min_clearance_m: float | None = Field(description="smallest planner clearance seen [m]")
    events: list[EventPublic] = Field(description="the most recent events, oldest first")


class ScenarioPublic(BaseModel):
    name: str
    description: str
    goal: list[float] = Field(description="[m]")
    start_q: list[float] | None = Field(description="[rad]")
    start_position: list[float] | None = Field(description="[m]")
    duration_s: float = Field(description="time of the scenario's last obstacle event [s]")
    obstacles: list[str] = Field(description="obstacle ids")


class ReplayRequest(Strict):
    model_config = examples({"scenario": "paper-sim-1", "rate_hz": 100.0, "loop": False})

    scenario: str = Field(
        min_length=1,
        max_length=64,
        pattern=SCENARIO_NAME_PATTERN,
        description="a shipped scenario's name (GET /scenarios): letters, digits, '-' and '_', no path or suffix",
    )
    rate_hz: Annotated[float, Field(allow_inf_nan=False, ge=1.0, le=1000.0)] = Field(
        100.0, description="frames per second"
    )
    loop: bool = Field(False, description="start over after the last event + 1 s (else keep the final scene)")


class ReplayPublic(BaseModel):
    scenario: str | None
    running: bool
    t: float = Field(description="scenario time of the last frame [s]")
    frames: int = Field(description="frames applied")
    rate_hz: float
    loop: bool
    world_version: int


class Percentiles(BaseModel):
    p50: float | None
    p99: float | None
    max: float | None


class ControlStats(BaseModel):
    ticks: int
    rate_hz: float = Field(description="periodic rate [Hz]")
    max_rate_hz: float = Field(description="upper bound with world-driven ticks [Hz]")
    tick_ms: Percentiles = Field(description="wall time per tick over the recent window [ms]")
    tick_cpu_ms: Percentiles = Field(description="CPU time of the control thread per tick [ms]")
    period_ms: Percentiles = Field(
        description="between the starts of consecutive ticks [ms]: the period, or less for world-driven ticks"
    )
    period_jitter_ms: float | None = Field(description="standard deviation of period_ms [ms]")
    decisions: int = Field(description="world versions planned with (recent window)")
    decision_ms: Percentiles = Field(description="a version's arrival to the end of its first tick [ms]")
    slowest_decisions: list[dict[str, float]] = Field(
        description="the 3 slowest: version, latency_ms = wait_ms (arrival to tick start) + tick_ms"
    )
