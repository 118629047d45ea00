"""The service's JSON answers as TypedDicts (what :mod:`server.clients.client` returns).

Mirrors ``server/api/schemas`` for a client that does not import the service. Positions [m] in
the robot base frame, joint angles [rad], quaternions ``wxyz``, durations [ms] unless ``_s``.
"""

from __future__ import annotations

from typing import Any, Literal, TypedDict

Json = dict[str, Any]


class Health(TypedDict):
    status: str
    robot: str
    database: Json | None
    world_version: int
    feed_age_s: float | None
    feed_stale: bool
    viewer_port: int | None


class Grid(TypedDict):
    """The A* grid [m]: ``lower`` included, ``upper`` excluded."""

    lower: list[float]
    upper: list[float]
    cell: float
    shape: list[int]


class Robot(TypedDict):
    name: str
    joints: list[str]
    lower: list[float]
    upper: list[float]
    velocity_limit: list[float]
    links: list[str]
    tool_offset: float
    mounting_plane_z: float
    home_q: list[float]
    reach_m: float
    kinematics_hash: str
    grid: Grid


class Fk(TypedDict):
    tool_position: list[float]
    tool_orientation: list[float]
    frames: dict[str, Json]


class Event(TypedDict):
    id: int
    kind: str
    t: float
    message: str
    detail: str
    step: int
    time_ms: float
    data: Json | None


class World(TypedDict):
    version: int
    obstacles: list[Json]
    stamp: float | None
    feed_age_s: float | None


class Path(TypedDict):
    waypoints: list[list[float]]
    cells: int
    length_m: float
    time_ms: float
    expanded: int
    inflation_m: float
    world_version: int | None


class JointChange(TypedDict):
    rmse_rad: float
    mean_abs_rad: float


class Reconfiguration(TypedDict):
    q: list[float]
    joint_change: JointChange
    position_error: float
    candidates: int
    checked: int
    rank: int | None
    refined: bool
    via: list[float] | None
    timings_ms: dict[str, float]
    world_version: int | None


class Task(TypedDict):
    id: str
    state: Literal["running", "holding", "done", "failed", "stopped"]
    reason: str | None
    goal: list[float]
    q_start: list[float]
    safety_distance_m: float
    mode: str
    elapsed_s: float
    progress: float
    distance_to_goal_m: float
    tool_position: list[float]
    path: list[list[float]] | None
    counts: dict[str, int]
    astar_ms: Json
    omrm_ms: Json
    min_clearance_m: float | None
    events: list[Event]


class Plan(TypedDict):
    reached_goal: bool
    final_state: str
    duration_s: float
    ticks: int
    subsampled: bool
    times: list[float]
    q: list[list[float]]
    tool: list[list[float]]
    waypoints: list[list[float]]
    events: list[Event]
    astar_ms: Json
    omrm_ms: Json
    max_tracking_error_m: float | None
    world_version: int | None


class Scenario(TypedDict):
    name: str
    description: str
    goal: list[float]
    start_q: list[float] | None
    start_position: list[float] | None
    duration_s: float
    obstacles: list[str]


class Replay(TypedDict):
    scenario: str | None
    running: bool
    t: float
    frames: int
    rate_hz: float
    loop: bool
    world_version: int


class State(TypedDict, total=False):
    """One ``/ws/state`` message; ``path`` only when it changed since this client's last message."""

    seq: int
    t: float
    q: list[float]
    tool_position: list[float]
    world_version: int
    feed_age_s: float | None
    task: Json
    path_version: int
    path: list[list[float]]
    timings: Json
    events: list[Event]


class FeedAnswer(TypedDict, total=False):
    """The answer to feed frames: an ack (``version``, ``stamp``, ``superseded``, ``stamps``) or an
    error for one frame (``error``, ``detail``, ``stamp``)."""

    version: int
    stamp: float | None
    superseded: int
    stamps: list[float]
    error: str
    detail: Any
