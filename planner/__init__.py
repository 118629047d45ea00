"""hybrid-planner: A* in task space plus online manipulator reconfiguration (OMRM).

This module is the public surface the service (``server/``) uses; nothing else in
``planner`` is imported from outside the package.
"""

from planner.astar import GridSpec, PathResult
from planner.database import Candidates, ConfigurationDatabase, build_database, ensure_database, load_database
from planner.errors import (
    DatabaseError,
    DatabaseMismatch,
    FallbackFailed,
    InObstacle,
    InvalidInput,
    InvalidObstacle,
    NoCollisionFreeCandidate,
    NoPath,
    OutsideGrid,
    OutsideWorkspace,
    PlannerError,
    RobotModelError,
    ScenarioError,
    StartInCollision,
    UnknownRobot,
    UnknownScenario,
    UnreachableTarget,
)
from planner.fallback import Reconfiguration
from planner.hybrid import (
    Event,
    HybridOptions,
    HybridPlanner,
    PlanResult,
    Session,
    StepResult,
    workspace_grid,
)
from planner.kinematics import capsule_segments, jacobian, link_frames, tool_position, tool_transform
from planner.obstacles import (
    KINDS,
    Obstacle,
    make_obstacle,
    matrix_to_quat,
    obstacle_from_dict,
    quat_to_matrix,
)
from planner.omrm import OMRMOptions, OMRMResult
from planner.omrm import warm_up as warm_up_omrm
from planner.robot import RobotModel, available_robots, load_robot
from planner.scenarios import Scenario, list_scenarios, load_scenario, load_shipped_scenario, scenario_names

__all__ = [
    "KINDS",
    "Candidates",
    "ConfigurationDatabase",
    "DatabaseError",
    "DatabaseMismatch",
    "Event",
    "FallbackFailed",
    "GridSpec",
    "HybridOptions",
    "HybridPlanner",
    "InObstacle",
    "InvalidInput",
    "InvalidObstacle",
    "NoCollisionFreeCandidate",
    "NoPath",
    "OMRMOptions",
    "OMRMResult",
    "Obstacle",
    "OutsideGrid",
    "OutsideWorkspace",
    "PathResult",
    "PlanResult",
    "PlannerError",
    "Reconfiguration",
    "RobotModel",
    "RobotModelError",
    "Scenario",
    "ScenarioError",
    "Session",
    "StartInCollision",
    "StepResult",
    "UnknownRobot",
    "UnknownScenario",
    "UnreachableTarget",
    "available_robots",
    "build_database",
    "capsule_segments",
    "ensure_database",
    "jacobian",
    "link_frames",
    "list_scenarios",
    "load_database",
    "load_robot",
    "load_scenario",
    "load_shipped_scenario",
    "make_obstacle",
    "matrix_to_quat",
    "obstacle_from_dict",
    "quat_to_matrix",
    "scenario_names",
    "tool_position",
    "tool_transform",
    "warm_up_omrm",
    "workspace_grid",
]
