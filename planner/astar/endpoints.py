"""Start and goal cells: the nearest free cell, and checks that name it when an endpoint is blocked."""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.errors import InObstacle, InvalidInput, OutsideGrid, OutsideWorkspace

from .checks import _occupied, _point
from .grid import GridSpec


def _cell_index(name: str, value: object, occupied: np.ndarray) -> np.ndarray:
    arr = np.asarray(value)
    integral = np.issubdtype(arr.dtype, np.integer) or (
        np.issubdtype(arr.dtype, np.floating) and bool(np.all(np.isfinite(arr) & (arr == np.round(arr))))
    )
    if arr.shape != (3,) or not integral:
        raise InvalidInput(f"{name} must be 3 integer cell indices, got {value!r}")
    idx = arr.astype(np.int64)
    if np.any(idx < 0) or np.any(idx >= occupied.shape):
        raise OutsideGrid(
            f"{name} {idx.tolist()} is outside the grid; indices must be in [0, {occupied.shape})"
        )
    if occupied[tuple(idx)]:
        raise InObstacle(name, None, idx, _nearest_free_index(occupied, idx + 0.5), None)
    return idx


@njit(cache=True)
def _nearest_free_kernel(occ, u, i0):  # type: ignore[no-untyped-def]
    """Index (3,) int64 of the free cell of ``occ`` (nx, ny, nz) bool whose centre (i + 0.5) is nearest
    to ``u`` (3,) [cells], ties to the smallest index; (-1, -1, -1) when none is free.

    Searches cube shells of growing Chebyshev radius r about ``i0`` (3,), the cell of u clipped to the
    grid: a centre on shell r is at least r - 1/2 from u, so once a free centre nearer than r + 1/2
    is known no later shell can hold a nearer one. Cost: the cells within the answer's distance.
    """
    nx, ny, nz = occ.shape
    best = np.full(3, -1, np.int64)
    best_d2 = np.inf
    r_max = max(i0[0], nx - 1 - i0[0], i0[1], ny - 1 - i0[1], i0[2], nz - 1 - i0[2])
    for r in range(r_max + 1):
        for i in range(max(i0[0] - r, 0), min(i0[0] + r, nx - 1) + 1):
            dx = i + 0.5 - u[0]
            for j in range(max(i0[1] - r, 0), min(i0[1] + r, ny - 1) + 1):
                dy = j + 0.5 - u[1]
                face = abs(i - i0[0]) == r or abs(j - i0[1]) == r
                step = 1 if face or r == 0 else 2 * r  # inside the shell's x-y faces: only k = i0 -/+ r
                for k in range(i0[2] - r, i0[2] + r + 1, step):
                    if k < 0 or k >= nz or occ[i, j, k]:
                        continue
                    dz = k + 0.5 - u[2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < best_d2 or (d2 == best_d2 and (i, j, k) < (best[0], best[1], best[2])):
                        best_d2 = d2
                        best[0], best[1], best[2] = i, j, k
        if best_d2 < (r + 0.5) ** 2:
            break
    return best


def _nearest_free_index(occupied: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Free cell whose centre is nearest to ``u`` (3,) in continuous index units (centre = i + 0.5)."""
    shape = np.asarray(occupied.shape)
    i0 = np.clip(np.floor(u).astype(np.int64), 0, shape - 1)
    found = _nearest_free_kernel(np.ascontiguousarray(occupied), np.asarray(u, dtype=np.float64), i0)
    return None if found[0] < 0 else found


def nearest_free_cell(grid: GridSpec, occupied: np.ndarray, p: np.ndarray) -> np.ndarray | None:
    """Centre (3,) [m] of the free cell nearest to ``p`` (3,) [m], or None when none is free."""
    near = _nearest_free_index(_occupied(occupied, grid.shape), (_point("p", p) - grid.origin) / grid.cell)
    return None if near is None else grid.center_of(near)


def _check_inside(name: str, grid: GridSpec, p: np.ndarray) -> None:
    """Raise :class:`OutsideWorkspace` (with the grid's corners) when p (3,) [m] is outside the grid."""
    if not bool(grid.contains(p)):
        nx, ny, nz = grid.shape
        raise OutsideWorkspace(name, p, grid.origin, grid.upper, f" ({nx}x{ny}x{nz} cells of {grid.cell} m)")


def _endpoint(name: str, grid: GridSpec, occupied: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Cell index (3,) of a start or goal position p (3,) [m].

    Raises:
        OutsideWorkspace: p is outside the grid (the error carries the grid's corners).
        InObstacle: p lies in an occupied cell (the error carries the nearest free cell's centre).
    """
    _check_inside(name, grid, p)
    idx = grid.index_of(p)
    if not occupied[tuple(idx)]:
        return idx
    near = _nearest_free_index(occupied, (p - grid.origin) / grid.cell)
    raise InObstacle(name, p, idx, near, None if near is None else grid.center_of(near))
