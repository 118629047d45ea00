"""The compiled (numba) 26-connected A* with its goal-region flood, and :func:`astar`."""

from __future__ import annotations

import heapq
import math
import threading

import numpy as np
from numba import njit

from planner.errors import NoPath

from .checks import _occupied
from .endpoints import _cell_index

# A* expansions before a flood of the goal's region starts alongside (see _astar_kernel).
FLOOD_AFTER = 4096
# Grids up to this many cells reuse one set of search arrays per thread (26 bytes a cell: 23 MB for
# the UR5e's whole-workspace grid at 0.02 m, 54 MB for the UR10e's) instead of allocating them per
# search (~0.5 ms there); larger grids (0.01 m) allocate per search.
SCRATCH_MAX_CELLS = 2_500_000
_SCRATCH = threading.local()

_OFFSETS = np.array(
    [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) != (0, 0, 0)
    ],
    dtype=np.int64,
)  # (26, 3)

_COSTS = np.sqrt((_OFFSETS**2).sum(axis=1)).astype(np.float64)  # (26,) 1, √2, √3 [cells]


@njit(cache=True)
def _astar_kernel(occ, start, goal, offsets, costs, flood_after, state, g, parent, seen, queue, fresh):  # type: ignore[no-untyped-def]
    """A* on a C-contiguous bool grid.

    ``state``, ``seen`` (>= n,) uint8 and ``g`` float64, ``parent``, ``queue`` (>= n,) int64 are
    scratch of at least n = nx·ny·nz entries; ``fresh``: state and seen are zero already (new
    arrays, whose pages the system zeroes only where they are touched), else they are cleared.

    After ``flood_after`` expansions, every further expansion also takes one step of a
    breadth-first flood of the goal's free region. The flood stops when it meets a cell A*
    has reached (both lie in one region: a path exists); if it runs out first, there is no
    path, found in O(size of the smaller region) instead of O(grid).

    Returns:
        ((K, 3) int64 path, or (0, 3) when there is none; cells expanded; size of the goal's
        region when the flood proved there is no path, else -1).
    """
    nx, ny, nz = occ.shape
    n = nx * ny * nz
    nyz = ny * nz
    flat = occ.reshape(n)
    if not fresh:
        state[:n] = 0  # 0 unseen, 1 open, 2 closed
    gx, gy, gz = goal[0], goal[1], goal[2]
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = (gx * ny + gy) * nz + gz
    g[s] = 0.0
    parent[s] = -1
    state[s] = 1
    h0 = math.sqrt(float((start[0] - gx) ** 2 + (start[1] - gy) ** 2 + (start[2] - gz) ** 2))
    heap = [(h0, h0, s)]  # (f, h, cell): ties go to the smaller h, i.e. the deeper cell
    expanded = 0
    found = False
    head = tail = 0  # the flood from the goal: seen and queue, cleared when it starts
    flooding = True
    while len(heap) > 0:
        _, _, u = heapq.heappop(heap)
        if state[u] == 2:
            continue
        state[u] = 2
        expanded += 1
        if u == t:
            found = True
            break
        ux = u // nyz
        uy = (u - ux * nyz) // nz
        uz = u - ux * nyz - uy * nz
        gu = g[u]
        for k in range(26):
            vx = ux + offsets[k, 0]
            vy = uy + offsets[k, 1]
            vz = uz + offsets[k, 2]
            if vx < 0 or vx >= nx or vy < 0 or vy >= ny or vz < 0 or vz >= nz:
                continue
            v = (vx * ny + vy) * nz + vz
            if flat[v] or state[v] == 2:
                continue
            ng = gu + costs[k]
            if state[v] == 0 or ng < g[v]:
                g[v] = ng
                parent[v] = u
                state[v] = 1
                hv = math.sqrt(float((vx - gx) ** 2 + (vy - gy) ** 2 + (vz - gz) ** 2))
                heapq.heappush(heap, (ng + hv, hv, v))
        if flooding and expanded > flood_after:
            if tail == 0:
                if not fresh:
                    seen[:n] = 0
                seen[t] = 1
                queue[0] = t
                tail = 1
            w = queue[head]
            head += 1
            wx = w // nyz
            wy = (w - wx * nyz) // nz
            wz = w - wx * nyz - wy * nz
            for k in range(26):
                vx = wx + offsets[k, 0]
                vy = wy + offsets[k, 1]
                vz = wz + offsets[k, 2]
                if vx < 0 or vx >= nx or vy < 0 or vy >= ny or vz < 0 or vz >= nz:
                    continue
                v = (vx * ny + vy) * nz + vz
                if flat[v] or seen[v] == 1:
                    continue
                if state[v] != 0:
                    flooding = False  # met the search from the start: a path exists
                    break
                seen[v] = 1
                queue[tail] = v
                tail += 1
            if flooding and head == tail:
                return np.empty((0, 3), np.int64), expanded, tail
    if not found:
        return np.empty((0, 3), np.int64), expanded, -1
    count = 0
    v = t
    while v != -1:
        count += 1
        v = parent[v]
    path = np.empty((count, 3), np.int64)
    v = t
    for i in range(count - 1, -1, -1):
        path[i, 0] = v // nyz
        path[i, 1] = (v - path[i, 0] * nyz) // nz
        path[i, 2] = v - path[i, 0] * nyz - path[i, 1] * nz
        v = parent[v]
    return path, expanded, -1


def _scratch(n: int) -> tuple[tuple[np.ndarray, ...], bool]:
    """(state, g, parent, seen, queue) of at least ``n`` entries, and whether they are new: this
    thread's own up to :data:`SCRATCH_MAX_CELLS` cells, else new ones."""
    if n > SCRATCH_MAX_CELLS:
        return _new_scratch(n), True
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or len(buf[0]) < n:
        buf = _SCRATCH.buf = _new_scratch(n)
    return buf, False


def _new_scratch(n: int) -> tuple[np.ndarray, ...]:
    return (
        np.zeros(n, np.uint8),
        np.empty(n, np.float64),
        np.empty(n, np.int64),
        np.zeros(n, np.uint8),
        np.empty(n, np.int64),
    )


def _search(occupied: np.ndarray, s: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, int]:
    (state, cost, parent, seen, queue), fresh = _scratch(occupied.size)
    path, expanded, goal_region = _astar_kernel(
        occupied, s, g, _OFFSETS, _COSTS, FLOOD_AFTER, state, cost, parent, seen, queue, fresh
    )
    if len(path) == 0:
        region = (
            f"the goal's free region has only {goal_region} cell{'s' * (goal_region != 1)}"
            if goal_region >= 0
            else f"only {expanded} free cells are reachable from the start"
        )
        raise NoPath(
            f"no 26-connected path of free cells from {s.tolist()} to {g.tolist()}: the goal is cut off "
            f"({region})"
        )
    return path, int(expanded)


def astar(occupied: np.ndarray, start_idx: np.ndarray, goal_idx: np.ndarray) -> np.ndarray:
    """Shortest 26-connected path of free cells (compiled with numba).

    Args:
        occupied: (nx, ny, nz) bool, True = blocked.
        start_idx: (3,) int start cell.
        goal_idx: (3,) int goal cell.

    Returns:
        (K, 3) int64 cell indices from start to goal (K = 1 when they coincide); consecutive
        cells are 26-neighbours and the length in cells (sum of 1, √2, √3) is minimal.
        When the search grows past :data:`FLOOD_AFTER` cells, a flood of the goal's free
        region runs alongside it, so an unreachable goal is reported after about twice the
        size of the smaller of the two regions, not of the whole grid.

    Raises:
        InvalidInput: a wrong shape, dtype or non-integer index.
        OutsideGrid: start or goal index outside the grid.
        InObstacle: start or goal in an occupied cell (the message names the nearest free cell).
        NoPath: the goal is not reachable through free cells.
    """
    occ = _occupied(occupied)
    s = _cell_index("start_idx", start_idx, occ)
    g = _cell_index("goal_idx", goal_idx, occ)
    return _search(occ, s, g)[0]
