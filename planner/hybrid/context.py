"""What a session of the hybrid planner reads and never changes (see :mod:`planner.hybrid`)."""

from __future__ import annotations

from dataclasses import dataclass

from planner.astar import GridSpec
from planner.database import ConfigurationDatabase
from planner.robot import RobotModel

from .options import HybridOptions


@dataclass(frozen=True)
class PlanningContext:
    """The fixed inputs of one session: the robot, its database, the A* grid and the options.

    :class:`~planner.hybrid.HybridPlanner` builds one per session; the session and its parts
    (tracking, policy, monitor) read it and never write it.

    Attributes:
        robot: the robot model.
        database: the configuration database built for ``robot``.
        grid: placement and resolution of the A* grid in the base frame.
        options: the session's planner settings.
    """

    robot: RobotModel
    database: ConfigurationDatabase
    grid: GridSpec
    options: HybridOptions

    @property
    def adaptive(self) -> bool:
        """The session runs in the adaptive mode (:mod:`planner.safety.adaptive`)."""
        return self.options.mode == "adaptive"
