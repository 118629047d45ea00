"""Request and response models of the HTTP and WebSocket API, one module per resource.

Frames and units: positions in the robot base frame [m], quaternions ``wxyz``, joint angles
[rad], velocities [m/s], durations [ms] unless a name says ``_s``. Families follow the
``<Thing>In`` / ``<Thing>Request`` (what a client sends) and ``<Thing>Public`` /
``<Thing>Response`` (what the service returns) pattern.
"""

from server.api.schemas.common import (
    ERROR_TEXT,
    MAX_COORD_M,
    MAX_EXTENT_M,
    MAX_OBSTACLES,
    MAX_SPEED_M_S,
    Coord,
    ErrorBody,
    Extent,
    Finite,
    JointVector,
    ObstacleId,
    Strict,
    Vec3,
    Wxyz,
    error_responses,
)
from server.api.schemas.events import EventPublic
from server.api.schemas.planning import (
    JointChange,
    PathRequest,
    PathResponse,
    PlanRequest,
    PlanResponse,
    ReconfigureRequest,
    ReconfigureResponse,
    TimingSummary,
)
from server.api.schemas.robot import FkRequest, FkResponse, FramePose, HealthResponse, RobotResponse
from server.api.schemas.stream import StateMessage, StateTask, TaskStateName, TimingsPublic
from server.api.schemas.tasks import (
    ControlStats,
    Percentiles,
    ReplayPublic,
    ReplayRequest,
    ScenarioPublic,
    TaskCreate,
    TaskPublic,
)
from server.api.schemas.world import (
    BoxIn,
    CapsuleIn,
    CylinderIn,
    FeedAck,
    FeedError,
    FeedFrame,
    ObstacleIn,
    ObstaclePublic,
    ObstaclesPut,
    SphereIn,
    WorldPublic,
)

__all__ = [
    "ERROR_TEXT",
    "MAX_COORD_M",
    "MAX_EXTENT_M",
    "MAX_OBSTACLES",
    "MAX_SPEED_M_S",
    "BoxIn",
    "CapsuleIn",
    "ControlStats",
    "Coord",
    "CylinderIn",
    "ErrorBody",
    "EventPublic",
    "Extent",
    "FeedAck",
    "FeedError",
    "FeedFrame",
    "Finite",
    "FkRequest",
    "FkResponse",
    "FramePose",
    "HealthResponse",
    "JointChange",
    "JointVector",
    "ObstacleId",
    "ObstacleIn",
    "ObstaclePublic",
    "ObstaclesPut",
    "PathRequest",
    "PathResponse",
    "Percentiles",
    "PlanRequest",
    "PlanResponse",
    "ReconfigureRequest",
    "ReconfigureResponse",
    "ReplayPublic",
    "ReplayRequest",
    "RobotResponse",
    "ScenarioPublic",
    "SphereIn",
    "StateMessage",
    "StateTask",
    "Strict",
    "TaskCreate",
    "TaskPublic",
    "TaskStateName",
    "TimingSummary",
    "TimingsPublic",
    "Vec3",
    "WorldPublic",
    "Wxyz",
    "error_responses",
]
