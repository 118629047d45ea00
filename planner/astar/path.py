"""The end-effector path: :func:`plan_path` (search, polyline, waypoints) and its :class:`PathResult`."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput

from .checks import _occupied, _point
from .endpoints import _check_inside, _endpoint
from .grid import GridSpec, _grid
from .search import _search
from .segments import SEGMENT_EPS
from .waypoints import _resample, _shortcut_kernel


@dataclass(frozen=True, eq=False)
class PathResult:
    """A planned end-effector path.

    Attributes:
        waypoints: (K, 3) [m]; ``waypoints[0]`` is the exact start, ``waypoints[-1]`` the
            exact goal, the rest lie on the grid polyline (see :func:`plan_path`).
        cells: (M, 3) int64 A* cell path from the start cell to the goal cell.
        length_m: length of the waypoint polyline [m].
        time_ms: wall time of the whole :func:`plan_path` call [ms].
        expanded: number of cells A* closed.
    """

    waypoints: np.ndarray
    cells: np.ndarray
    length_m: float
    time_ms: float
    expanded: int


def _spacing_bounds(
    grid: GridSpec, delta_lower: float | None, delta_upper: float | None
) -> tuple[float, float]:
    """(delta_lower, delta_upper) [m] with their defaults (cell / 2, cell).

    Raises:
        InvalidInput: delta_upper not a finite length > 0, or delta_lower outside [0, delta_upper / 2].
    """
    upper = grid.cell if delta_upper is None else float(delta_upper)
    lower = upper / 2.0 if delta_lower is None else float(delta_lower)
    if not math.isfinite(upper) or upper <= 0.0:
        raise InvalidInput(f"delta_upper must be a finite length > 0 [m], got {delta_upper!r}")
    if not math.isfinite(lower) or not 0.0 <= lower <= upper / 2.0:
        raise InvalidInput(
            f"delta_lower must be in [0, delta_upper / 2] = [0, {upper / 2.0}] m so that even splits meet "
            f"both bounds, got {delta_lower!r}"
        )
    return lower, upper


def _grid_polyline(grid: GridSpec, start: np.ndarray, goal: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The polyline (V, 3) [m] ``[start, centre(cell_0), ..., centre(cell_M-1), goal]`` of an A*
    cell path (M, 3), without a cell centre that coincides with the start or the goal."""
    # one cell: the straight segment stays in it (a cube is convex), skip the detour via its centre
    poly = np.vstack([start, goal] if len(cells) == 1 else [start, grid.center_of(cells), goal])
    step = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    keep = np.ones(len(poly), dtype=bool)
    keep[1:-1] = (step[:-1] > 1e-12) & (step[1:] > 1e-12)  # a start or goal right on its cell centre
    return poly[keep]


def plan_path(
    grid: GridSpec,
    occupied: np.ndarray,
    start_m: np.ndarray,
    goal_m: np.ndarray,
    *,
    delta_lower: float | None = None,
    delta_upper: float | None = None,
    shortcut: bool = False,
) -> PathResult:
    """Plan the end-effector path from ``start_m`` to ``goal_m`` on the occupancy grid.

    The grid polyline is ``[start, centre(cell_0), ..., centre(cell_M-1), goal]`` (just
    ``[start, goal]`` when both lie in one cell). With ``shortcut=True`` it is first
    shortened greedily by line of sight: from each kept vertex, skip ahead while the
    straight segment to the next vertex still lies in free cells (an exact cell traversal
    rather than samples, which could clip an occupied corner between them); the result is
    never longer. The default (False) reproduces the paper's cell-to-cell path.

    Then the spacing of eq. 4c, ``delta_lower <= |x_k - x_k-1| <= delta_upper``: a vertex
    closer than ``delta_lower`` to the previous kept one is dropped when the chord that
    replaces it is free (with the defaults this only drops the start and goal cell centres);
    the exact goal is always kept, and a too-short final segment is merged backwards by
    dropping the waypoint before the goal. Segments longer than ``delta_upper`` are split
    into equal pieces, all > delta_upper / 2 >= delta_lower. Exceptions: a start and goal
    closer than ``delta_lower`` give the single short segment ``[start, goal]``, and a merge
    whose chord would cross an occupied cell is not made, so a too-short segment can remain
    right next to an obstacle (with the default bounds only the first or the last one).
    Every waypoint and every segment keeps the clearance guaranteed by :func:`occupancy`.

    Args:
        grid: the grid ``occupied`` was built on.
        occupied: (nx, ny, nz) bool from :func:`occupancy`.
        start_m: (3,) [m] start position in the base frame.
        goal_m: (3,) [m] goal position.
        delta_lower: δ_L [m], 0 <= δ_L <= δ_U / 2 (default cell / 2).
        delta_upper: δ_U [m] > 0 (default cell).
        shortcut: apply line-of-sight shortcutting.

    Returns:
        The :class:`PathResult`.

    Raises:
        InvalidInput: wrong shapes, NaN/inf, or bad spacing bounds.
        OutsideWorkspace: start or goal outside the grid (it carries the grid's corners), checked first.
        InObstacle: start or goal in an occupied cell (it carries the nearest free cell's centre).
        NoPath: the goal cell is not reachable through free cells.
    """
    t0 = time.perf_counter()
    occ = _occupied(occupied, _grid(grid).shape)
    start, goal = _point("start_m", start_m), _point("goal_m", goal_m)
    lower, upper = _spacing_bounds(grid, delta_lower, delta_upper)
    _check_inside("start_m", grid, start)  # a request outside the grid before a cell in an obstacle
    _check_inside("goal_m", grid, goal)
    s = _endpoint("start_m", grid, occ, start)
    g = _endpoint("goal_m", grid, occ, goal)
    cells, expanded = _search(occ, s, g)
    poly = _grid_polyline(grid, start, goal, cells)
    if shortcut:
        poly = poly[_shortcut_kernel(occ, grid.origin, grid.cell, np.ascontiguousarray(poly), SEGMENT_EPS)]
    waypoints = _resample(grid, occ, poly, lower, upper)
    waypoints[0], waypoints[-1] = start, goal
    length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    for arr in (waypoints, cells):
        arr.setflags(write=False)
    return PathResult(
        waypoints=waypoints,
        cells=cells,
        length_m=length,
        time_ms=(time.perf_counter() - t0) * 1e3,
        expanded=expanded,
    )
