"""One-shot planning: ``POST /path`` (A*), ``POST /reconfigure`` (OMRM) and ``POST /plan`` (the batch hybrid plan).

Every request may carry its own ``obstacles``: they apply to that request only. Without them the
live world is used, as one snapshot taken when the request arrives (its version is returned).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from server.api.schemas.common import (
    EXAMPLE_BOX,
    EXAMPLE_GOAL,
    EXAMPLE_Q,
    EXAMPLE_START,
    MAX_OBSTACLES,
    JointVector,
    Strict,
    Vec3,
    examples,
)
from server.api.schemas.events import EventPublic
from server.api.schemas.world import ObstacleIn, unique_ids

SafetyDistance = Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=0.5)]


class _WithObstacles(Strict):
    obstacles: list[ObstacleIn] | None = Field(
        None,
        max_length=MAX_OBSTACLES,
        description="the obstacles for this request only; default: the live world (a snapshot)",
    )
    safety_distance: SafetyDistance | None = Field(
        None, description="robot-obstacle clearance [m]; default: the service's"
    )

    @model_validator(mode="after")
    def _check(self) -> _WithObstacles:
        unique_ids(self.obstacles or [])
        return self


class PathRequest(_WithObstacles):
    model_config = examples({"start": EXAMPLE_START, "goal": EXAMPLE_GOAL, "obstacles": [EXAMPLE_BOX]})

    start: Vec3 = Field(description="tool start position [m]")
    goal: Vec3 = Field(description="tool goal position [m]")
    ee_clearance: SafetyDistance | None = Field(
        None, description="extra clearance of the tool path beyond the safety distance [m]"
    )
    shortcut: bool = Field(False, description="line-of-sight shortcutting (off: the paper's cell path)")


class PathResponse(BaseModel):
    waypoints: list[list[float]] = Field(
        description="(K, 3) [m]: the exact start, grid waypoints, the exact goal"
    )
    cells: int = Field(description="cells on the A* grid path")
    length_m: float
    time_ms: float = Field(description="A* (plan_path) wall time [ms]")
    expanded: int = Field(description="cells A* closed")
    inflation_m: float = Field(description="obstacles were inflated by this for the tool path [m]")
    world_version: int | None = Field(description="live world version used; null: the request's obstacles")


class ReconfigureRequest(_WithObstacles):
    model_config = examples({"position": EXAMPLE_GOAL, "q": EXAMPLE_Q, "obstacles": [EXAMPLE_BOX]})

    position: Vec3 = Field(description="target tool position x_k [m]")
    q: JointVector = Field(description="current configuration [rad]")
    refine: bool = Field(True, description="damped least-squares refinement of the picked candidate")
    transition_check: bool = Field(True, description="check the joint motion from q to the answer")


class JointChange(BaseModel):
    rmse_rad: float = Field(description="RMSE over the joints between q and the answer [rad] (the ranking)")
    mean_abs_rad: float = Field(description="mean absolute joint change [rad]")


class ReconfigureResponse(BaseModel):
    q: list[float] = Field(description="the free configuration reaching the position nearest to q [rad]")
    joint_change: JointChange
    position_error: float = Field(description="|F(q) - position| [m]")
    candidates: int = Field(description="database configurations within zeta of the position")
    checked: int = Field(description="ranked candidates examined (the answer included)")
    rank: int | None = Field(description="the answer's place in the RMSE ranking (0: nearest)")
    refined: bool
    via: list[float] | None = Field(
        description="a configuration to pass through on the way to q [rad] (the straight motion to q "
        "collides; both legs are checked); null: move straight to q"
    )
    path: list[list[float]] | None = Field(
        None,
        description="when OMRM's latency bound ended its search: the fallback planner's (RRT-Connect) "
        "checked joint path from q to the answer [rad], each (6,); null: OMRM answered",
    )
    timings_ms: dict[str, float] = Field(description="per stage and total [ms]")
    world_version: int | None = Field(description="live world version used; null: the request's obstacles")


class PlanRequest(_WithObstacles):
    model_config = examples({"goal": EXAMPLE_GOAL, "q_start": EXAMPLE_Q, "obstacles": [EXAMPLE_BOX]})

    goal: Vec3 = Field(description="goal tool position [m]")
    q_start: JointVector | None = Field(None, description="start configuration [rad]; default: the arm's")
    dt: Annotated[float, Field(allow_inf_nan=False, ge=0.002, le=0.1)] = Field(
        0.02, description="control period of the simulation [s]"
    )
    max_duration_s: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=120.0)] = Field(
        30.0, description="give up after this much simulated time [s]"
    )
    max_samples: Annotated[int, Field(ge=2, le=100_000)] | None = Field(
        None, description="subsample the trajectory to at most this many samples; default: the service's"
    )
    mode: Literal["paper", "adaptive"] | None = Field(
        None, description="paper (fixed safety distance) or adaptive (ISO/TS 15066); default: paper"
    )


class TimingSummary(BaseModel):
    count: int
    median: float | None = None
    max: float | None = None


class PlanResponse(BaseModel):
    reached_goal: bool
    final_state: str = Field(description="goal_reached | failed")
    duration_s: float = Field(description="simulated time of the whole run [s]")
    ticks: int = Field(description="control ticks simulated")
    subsampled: bool = Field(description="times/q/tool hold every n-th tick (and the last)")
    times: list[float] = Field(description="(T,) [s]")
    q: list[list[float]] = Field(description="(T, 6) joint trajectory [rad]")
    tool: list[list[float]] = Field(description="(T, 3) tool positions [m]")
    waypoints: list[list[float]] = Field(description="the last A* path (W, 3) [m]")
    events: list[EventPublic] = Field(description="the planner's events, oldest first")
    astar_ms: TimingSummary
    omrm_ms: TimingSummary
    max_tracking_error_m: float | None = Field(
        description="largest |F(theta_k) - x_k| at reached waypoints [m]"
    )
    world_version: int | None = Field(
        description="live world version held static; null: the request's obstacles"
    )
