"""The A* grid of a robot: its whole reachable workspace, or a part of it (:func:`workspace_grid`).

A* knows nothing about robots; this is where the two meet. The robot's workspace
(:attr:`RobotModel.workspace`, from ``reach_m`` in its ``robot.yaml``) is the box around the
base axis that holds every tool point above the mounting plane; the default grid is the
smallest grid on the base frame's lattice of the cell size that holds that box.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.astar import GridSpec
from planner.errors import InvalidInput
from planner.robot import RobotModel

DEFAULT_CELL_M = 0.02  # the paper's A* cell [m]


def workspace_grid(
    robot: RobotModel,
    cell: float = DEFAULT_CELL_M,
    origin: Sequence[float] | np.ndarray | None = None,
    shape: Sequence[int] | None = None,
) -> GridSpec:
    """The A* grid of ``robot``: its whole workspace, or the part ``origin`` and ``shape`` give.

    Args:
        robot: the robot model.
        cell: edge of a cubic cell [m].
        origin: (3,) [m] min corner of a narrower grid, base frame; give it with ``shape``.
        shape: (nx, ny, nz) cells of a narrower grid.

    Returns:
        :meth:`GridSpec.covering` of ``robot.workspace`` when neither is given, else that grid.

    Raises:
        InvalidInput: only one of ``origin`` and ``shape``, a bad cell, or a narrower grid that
            does not lie inside the workspace grid (nothing beyond it is reachable; the message
            gives the workspace's corners).
    """
    whole = GridSpec.covering(robot.workspace[0], robot.workspace[1], cell)
    if origin is None and shape is None:
        return whole
    if origin is None or shape is None:
        raise InvalidInput("give both origin [m] and shape (cells) of a narrower A* grid, or neither")
    grid = GridSpec(origin=np.asarray(origin, dtype=float), cell=cell, shape=tuple(shape))  # type: ignore[arg-type]
    if not whole.holds(grid):
        lo, hi = np.round(grid.origin, 4).tolist(), np.round(grid.upper, 4).tolist()
        raise InvalidInput(
            f"the A* grid from {lo} to {hi} m reaches beyond {robot.name}'s workspace grid: {whole.describe()}; "
            "narrow it to lie inside, or leave origin and shape unset for the whole workspace"
        )
    return grid
