"""``/ws/state``: one frame of the robot's live state."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from server.api.schemas.events import EventPublic

TaskStateName = Literal["idle", "running", "holding", "done", "failed", "stopped"]


class StateTask(BaseModel):
    id: str | None = Field(None, description="the active or last task; null before the first")
    state: TaskStateName
    progress: float | None = Field(None, description="[0, 1] along the task's path")
    goal: list[float] | None = Field(
        description="goal tool position [m] (the task's, else the viewer's gizmo)"
    )
    safety_distance_m: float = Field(description="what the next task will use [m]")


class TimingsPublic(BaseModel):
    astar_ms: float | None = None
    omrm_ms: float | None = None
    clearance_m: float | None = Field(None, description="smallest robot-obstacle distance [m]")


class StateMessage(BaseModel):
    """One frame of ``/ws/state``. ``path`` is sent when it changed (and in the first frame);
    ``events`` holds the events this client has not seen yet."""

    seq: int = Field(description="bumped by every state change")
    t: float = Field(description="server monotonic time [s]")
    q: list[float] = Field(description="[rad]")
    tool_position: list[float] = Field(description="[m]")
    world_version: int
    feed_age_s: float | None
    task: StateTask
    path_version: int
    path: list[list[float]] | None = Field(None, description="A* waypoints [m]; absent when unchanged")
    timings: TimingsPublic
    events: list[EventPublic] = Field(description="events this client has not seen yet, oldest first")
