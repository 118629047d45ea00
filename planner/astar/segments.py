"""Exact cell traversal of straight segments (Amanatides-Woo) and the blocked-path check."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.errors import InvalidInput

from .checks import _occupied, _points
from .grid import GridSpec, _grid

# Parameter slack [fraction of a segment] of the exact segment traversal: a segment that
# clips a cell corner by less than this is not said to enter that cell.
SEGMENT_EPS = 1e-9


@njit(cache=True)
def _box_has_free(occ, lo, hi):  # type: ignore[no-untyped-def]
    """Whether a cell with lo <= index <= hi (per axis) is inside the grid and free."""
    for x in range(max(lo[0], 0), min(hi[0], occ.shape[0] - 1) + 1):
        for y in range(max(lo[1], 0), min(hi[1], occ.shape[1] - 1) + 1):
            for z in range(max(lo[2], 0), min(hi[2], occ.shape[2] - 1) + 1):
                if not occ[x, y, z]:
                    return True
    return False


@njit(cache=True)
def _point_free(occ, origin, cell, p, eps):  # type: ignore[no-untyped-def]
    """Whether p lies in the closure of a free cell (both sides count on a cell face)."""
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for ax in range(3):
        u = (p[ax] - origin[ax]) / cell
        r = round(u)
        if abs(u - r) < eps:
            lo[ax], hi[ax] = r - 1, r
        else:
            lo[ax] = hi[ax] = math.floor(u)
    return _box_has_free(occ, lo, hi)


@njit(cache=True)
def _segment_free(occ, origin, cell, a, b, eps):  # type: ignore[no-untyped-def]
    """Whether every point of the segment a→b lies in the closure of a free cell.

    Amanatides-Woo traversal in cell units; a piece shorter than ``eps`` (as a fraction of
    the segment) is ignored, so touching a cell at a corner, or starting on a cell face,
    does not count as entering it. On an axis along which the segment does not move and
    that it runs on a cell face, the cells on both sides are candidates.
    """
    ua = (a - origin) / cell
    d = (b - origin) / cell - ua
    i = np.empty(3, np.int64)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    step = np.zeros(3, np.int64)
    tmax = np.full(3, np.inf)
    tdelta = np.full(3, np.inf)
    for ax in range(3):
        i[ax] = math.floor(ua[ax])
        lo[ax] = hi[ax] = i[ax]
        if d[ax] > 0.0:
            step[ax] = 1
            tmax[ax] = (i[ax] + 1 - ua[ax]) / d[ax]
            tdelta[ax] = 1.0 / d[ax]
        elif d[ax] < 0.0:
            step[ax] = -1
            tmax[ax] = (i[ax] - ua[ax]) / d[ax]
            tdelta[ax] = -1.0 / d[ax]
        else:
            r = round(ua[ax])
            if abs(ua[ax] - r) < eps:
                lo[ax], hi[ax] = r - 1, r
    t_in = 0.0
    while True:
        t_out = min(tmax[0], tmax[1], tmax[2])
        if min(t_out, 1.0) - t_in > eps:  # the segment really runs through cell i
            for ax in range(3):
                if step[ax] != 0:
                    lo[ax] = hi[ax] = i[ax]
            if not _box_has_free(occ, lo, hi):
                return False
        if t_out >= 1.0:
            return True
        for ax in range(3):  # cross every plane met within eps at once (corners are not entered)
            if tmax[ax] <= t_out + eps:
                i[ax] += step[ax]
                tmax[ax] += tdelta[ax]
        t_in = t_out


@njit(cache=True)
def _first_blocked_kernel(occ, origin, cell, W, start, eps):  # type: ignore[no-untyped-def]
    if not _point_free(occ, origin, cell, W[start], eps):
        return start
    for k in range(start + 1, W.shape[0]):
        if not _segment_free(occ, origin, cell, W[k - 1], W[k], eps):
            return k
    return -1


def first_blocked(
    grid: GridSpec, occupied: np.ndarray, waypoints: np.ndarray, from_index: int = 0
) -> int | None:
    """First waypoint of the rest of a path that a (new) occupancy blocks.

    Waypoint ``from_index`` is blocked when it lies in no free cell (a point on a cell face
    belongs to the cells on both sides); waypoint ``k > from_index`` when the straight
    segment from waypoint ``k - 1`` leaves the free cells (exact cell traversal; pieces
    shorter than :data:`SEGMENT_EPS` of the segment are ignored). Leaving the grid blocks.

    Args:
        grid: the grid ``occupied`` was built on.
        occupied: (nx, ny, nz) bool.
        waypoints: (K, 3) [m].
        from_index: first waypoint to check (the one the robot is at or heading to).

    Returns:
        The index of the first blocked waypoint, or None when the rest of the path is free.
    """
    occ = _occupied(occupied, _grid(grid).shape)
    W = np.ascontiguousarray(_points("waypoints", waypoints))
    if isinstance(from_index, bool) or not isinstance(from_index, (int, np.integer)) or not 0 <= from_index:
        raise InvalidInput(f"from_index must be an integer >= 0, got {from_index!r}")
    if from_index >= len(W):
        return None
    k = int(_first_blocked_kernel(occ, grid.origin, grid.cell, W, int(from_index), SEGMENT_EPS))
    return None if k < 0 else k


def path_blocked(grid: GridSpec, occupied: np.ndarray, waypoints: np.ndarray, from_index: int = 0) -> bool:
    """Whether :func:`first_blocked` finds a blocked waypoint (then re-plan at once)."""
    return first_blocked(grid, occupied, waypoints, from_index) is not None
