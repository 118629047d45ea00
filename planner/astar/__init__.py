"""3D grid A* for the end-effector path in task space (section III of the paper).

A* knows nothing about robots: it takes a boolean occupancy grid and returns the shortest
26-connected path of free cells, with g = path length in cells (edge costs 1, √2, √3) and
h = Euclidean distance to the goal cell (eq. 6-7). Both are metric, so h is admissible and
consistent and the returned path is optimal on the grid.

Frames and units: every position is in the robot base frame [m]; cell indices ``(i, j, k)``
count cells along x, y, z from the grid's min corner ``GridSpec.origin``.

Safety guarantee of :func:`occupancy`: a cell is occupied when its centre lies within
``inflation_m + cell·√3/2`` of an obstacle. The distance to an obstacle is 1-Lipschitz and
every point of a closed cell is within ``cell·√3/2`` (half its diagonal) of the centre, so
every point of a free cell is farther than ``inflation_m`` from every obstacle. A straight
segment between the centres of two 26-adjacent cells lies in the union of the two closed
cells, so it shares that clearance. Every other segment (a merge or a shortcut made by
:func:`plan_path`, a segment :func:`first_blocked` passes) is checked by an exact cell
traversal (Amanatides-Woo) to lie in closed free cells, up to slivers shorter than
:data:`SEGMENT_EPS` of its length, so the whole waypoint polyline keeps the clearance.

Modules, in the order of the data flow: :mod:`~planner.astar.checks` (input checks),
:mod:`~planner.astar.grid` (:class:`GridSpec`), :mod:`~planner.astar.occupancy`
(:func:`occupancy`), :mod:`~planner.astar.endpoints` (:func:`nearest_free_cell`, start and
goal checks), :mod:`~planner.astar.search` (the numba kernel, :func:`astar`),
:mod:`~planner.astar.reference` (:func:`astar_reference`), :mod:`~planner.astar.segments`
(exact segment traversal, :func:`first_blocked`, :func:`path_blocked`),
:mod:`~planner.astar.waypoints` (shortcutting, the spacing of eq. 4c),
:mod:`~planner.astar.path` (:func:`plan_path`, :class:`PathResult`).
"""

from __future__ import annotations

from .endpoints import nearest_free_cell
from .grid import MAX_CELLS, GridSpec
from .occupancy import occupancy
from .path import PathResult, plan_path
from .reference import astar_reference
from .search import astar
from .segments import SEGMENT_EPS, first_blocked, path_blocked

__all__ = [
    "MAX_CELLS",
    "SEGMENT_EPS",
    "GridSpec",
    "PathResult",
    "astar",
    "astar_reference",
    "first_blocked",
    "nearest_free_cell",
    "occupancy",
    "path_blocked",
    "plan_path",
]
