"""The plain-Python heapq A* with the semantics of the compiled one (benchmark, cross-check)."""

from __future__ import annotations

import heapq
import math

import numpy as np

from planner.errors import NoPath

from .checks import _occupied
from .endpoints import _cell_index
from .search import _COSTS, _OFFSETS


def astar_reference(occupied: np.ndarray, start_idx: np.ndarray, goal_idx: np.ndarray) -> np.ndarray:
    """Plain-Python heapq A* with the semantics of :func:`astar` (benchmark and cross-check)."""
    occ = _occupied(occupied)
    s, g = _cell_index("start_idx", start_idx, occ), _cell_index("goal_idx", goal_idx, occ)
    nx, ny, nz = occ.shape
    blocked = occ.reshape(-1).tolist()
    steps = [(int(dx), int(dy), int(dz), float(c)) for (dx, dy, dz), c in zip(_OFFSETS, _COSTS, strict=True)]
    gx, gy, gz = (int(v) for v in g)
    start = (int(s[0]) * ny + int(s[1])) * nz + int(s[2])
    target = (gx * ny + gy) * nz + gz
    best: dict[int, float] = {start: 0.0}
    parent: dict[int, int] = {start: -1}
    closed: set[int] = set()
    h0 = math.dist(s.tolist(), g.tolist())
    heap = [(h0, h0, start)]
    while heap:
        _, _, u = heapq.heappop(heap)
        if u in closed:
            continue
        closed.add(u)
        if u == target:
            break
        ux, rem = divmod(u, ny * nz)
        uy, uz = divmod(rem, nz)
        gu = best[u]
        for dx, dy, dz, c in steps:
            vx, vy, vz = ux + dx, uy + dy, uz + dz
            if not (0 <= vx < nx and 0 <= vy < ny and 0 <= vz < nz):
                continue
            v = (vx * ny + vy) * nz + vz
            if blocked[v] or v in closed:
                continue
            ng = gu + c
            if ng < best.get(v, math.inf):
                best[v] = ng
                parent[v] = u
                hv = math.sqrt((vx - gx) ** 2 + (vy - gy) ** 2 + (vz - gz) ** 2)
                heapq.heappush(heap, (ng + hv, hv, v))
    if target not in closed:
        raise NoPath(f"no 26-connected path of free cells from {s.tolist()} to {g.tolist()}")
    out = []
    v = target
    while v != -1:
        out.append(np.unravel_index(v, occ.shape))
        v = parent[v]
    return np.array(out[::-1], dtype=np.int64).reshape(-1, 3)
