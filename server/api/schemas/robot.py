"""The robot, forward kinematics and the health summary."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from server.api.schemas.common import EXAMPLE_Q, JointVector, Strict, examples


class GridPublic(BaseModel):
    """The A* grid: the robot's whole workspace by default (``reach_m`` of robot.yaml), or the part the
    settings ``grid_origin`` and ``grid_shape`` give; a start or goal outside it is 422 ``OutsideWorkspace``."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "lower": [-1.14, -1.14, 0.0],
                    "upper": [1.16, 1.16, 1.32],
                    "cell": 0.02,
                    "shape": [115, 115, 66],
                }
            ]
        }
    )

    lower: list[float] = Field(description="(3,) min corner [m], base frame (included)")
    upper: list[float] = Field(description="(3,) max corner [m], base frame (excluded)")
    cell: float = Field(description="edge of a cubic cell [m]")
    shape: list[int] = Field(description="cells along x, y, z")


class RobotResponse(BaseModel):
    name: str
    joints: list[str]
    lower: list[float] = Field(description="[rad]")
    upper: list[float] = Field(description="[rad]")
    velocity_limit: list[float] = Field(description="[rad/s]")
    links: list[str] = Field(description="links carrying collision geometry")
    tool_offset: float = Field(description="tool centre point distance from the flange [m]")
    mounting_plane_z: float = Field(description="[m]")
    home_q: list[float] = Field(description="the start/rest pose [rad] (robot.yaml home_q_deg)")
    reach_m: float = Field(
        description="the flange's largest distance from the shoulder joint [m] (robot.yaml)"
    )
    kinematics_hash: str
    grid: GridPublic = Field(description="the A* grid start and goal positions must lie in")


class FkRequest(Strict):
    model_config = examples({"q": EXAMPLE_Q})

    q: JointVector


class FramePose(BaseModel):
    position: list[float] = Field(description="[m], base frame")
    wxyz: list[float]


class FkResponse(BaseModel):
    tool_position: list[float] = Field(description="tool centre point [m], base frame")
    tool_orientation: list[float] = Field(description="tool frame wxyz")
    frames: dict[str, FramePose] = Field(
        description="base_T_frame per name: the base, each joint's child link, flange, every link of "
        "GET /robot (the gripper) and tcp (the tool centre point)"
    )


class HealthResponse(BaseModel):
    status: Literal["ok"]
    robot: str
    database: dict | None = Field(
        description="database summary (header and sizes, no file path); null when none is loaded"
    )
    world_version: int
    feed_age_s: float | None
    feed_stale: bool
    viewer_port: int | None = Field(description="port of the 3D viewer; null when it is off")
    controller: ControllerHealth


class ControllerHealth(BaseModel):
    """Where the control loop runs and how it is (``HYBRID_PLANNER_CONTROLLER``)."""

    mode: Literal["process", "inline"]
    pid: int = Field(description="the process that runs the control loop")
    priority: str = Field(description="the scheduling priority it runs at, or why it could not raise it")
    api_link: str | None = Field(
        description="why the controller holds the arm for a silent API process; null while the link is fine"
    )
