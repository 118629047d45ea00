import numpy as np
from fastapi import APIRouter

from planner import InvalidInput, RobotModel, link_frames, tool_transform
from server.api.schemas import FkRequest, FkResponse, FramePose, GridPublic, RobotResponse, error_responses
from server.deps import RobotDep, RuntimeDep
from server.viewer.geometry import wxyz_from_matrix

router = APIRouter(tags=["robot"])


@router.get("/robot", responses=error_responses())
def describe(robot: RobotDep, rt: RuntimeDep) -> RobotResponse:
    """Joints, joint limits, collision links, tool offset and reach of the loaded robot, and the A* grid."""
    grid = rt.planner.grid
    return RobotResponse(
        **robot.describe(),
        grid=GridPublic(
            lower=np.round(grid.origin, 9).tolist(),
            upper=np.round(grid.upper, 9).tolist(),
            cell=grid.cell,
            shape=list(grid.shape),
        ),
    )


@router.post("/fk", responses=error_responses(403, 413, 422))
def forward_kinematics(body: FkRequest, robot: RobotDep) -> FkResponse:
    """Tool pose and every frame (base frame; positions [m], orientations wxyz) at ``q`` [rad]:
    each link ``/robot`` lists, the flange and the tool centre point ``tcp``."""
    q = np.asarray(body.q, dtype=np.float64)
    outside = np.flatnonzero((q < robot.lower) | (q > robot.upper))
    if outside.size:
        i = int(outside[0])
        raise InvalidInput(f"q[{i}] = {q[i]} rad is outside [{robot.lower[i]:.4f}, {robot.upper[i]:.4f}] rad")
    T = tool_transform(robot, q)[0]
    return FkResponse(
        tool_position=T[:3, 3].tolist(),
        tool_orientation=wxyz_from_matrix(T[:3, :3]).tolist(),
        frames={
            name: FramePose(position=P[:3, 3].tolist(), wxyz=wxyz_from_matrix(P[:3, :3]).tolist())
            for name, P in named_frames(robot, q, T).items()
        },
    )


def named_frames(robot: RobotModel, q: np.ndarray, base_T_tcp: np.ndarray) -> dict[str, np.ndarray]:
    """base_T_<frame> (4, 4) at ``q`` (6,) [rad]: the chain's links (base, then each joint's child),
    the flange, every link ``/robot`` lists and the tool centre point.

    A listed link past the chain (the gripper) sits on the flange, as the shipped URDFs mount it.
    """
    F = link_frames(robot, q)[0]  # (n + 1, 4, 4)
    frames = dict(zip(robot.frame_names, F, strict=True))
    flange = F[-1] @ robot.last_T_flange
    frames[robot.settings.get("flange_link", "flange")] = flange
    for link in robot.links:
        frames.setdefault(link, flange)
    frames[robot.settings.get("tool_link", "tcp")] = base_T_tcp
    return frames
