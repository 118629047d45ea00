import numpy as np
from fastapi import APIRouter

from planner import InvalidInput, link_frames, tool_transform
from server.api.schemas import FkRequest, FkResponse, FramePose, RobotResponse
from server.deps import RobotDep
from server.viewer.geometry import wxyz_from_matrix

router = APIRouter(tags=["robot"])


@router.get("/robot")
def describe(robot: RobotDep) -> RobotResponse:
    """Joints, joint limits, collision links and tool offset of the loaded robot."""
    return RobotResponse(**robot.describe())


@router.post("/fk")
def forward_kinematics(body: FkRequest, robot: RobotDep) -> FkResponse:
    """Tool pose and every link frame (base frame; positions [m], orientations wxyz) at ``q`` [rad]."""
    q = np.asarray(body.q, dtype=np.float64)
    outside = np.flatnonzero((q < robot.lower) | (q > robot.upper))
    if outside.size:
        i = int(outside[0])
        raise InvalidInput(f"q[{i}] = {q[i]} rad is outside [{robot.lower[i]:.4f}, {robot.upper[i]:.4f}] rad")
    F = link_frames(robot, q)[0]  # (n + 1, 4, 4)
    T = tool_transform(robot, q)[0]
    wxyz = wxyz_from_matrix(F[:, :3, :3])
    return FkResponse(
        tool_position=T[:3, 3].tolist(),
        tool_orientation=wxyz_from_matrix(T[:3, :3]).tolist(),
        frames={
            name: FramePose(position=F[i, :3, 3].tolist(), wxyz=wxyz[i].tolist())
            for i, name in enumerate(robot.frame_names)
        },
    )
