"""Start and goal cells: the nearest free cell, and checks that name it when an endpoint is blocked."""

from __future__ import annotations

import numpy as np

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


def _nearest_free_index(occupied: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Free cell whose centre is nearest to ``u`` (3,) in continuous index units (centre = i + 0.5)."""
    free = ~occupied
    shape = np.asarray(occupied.shape)
    i0 = np.clip(np.floor(u).astype(np.int64), 0, shape - 1)
    r = 1
    while True:  # grow a cube about i0 until it holds a free cell
        lo, hi = np.maximum(i0 - r, 0), np.minimum(i0 + r + 1, shape)
        found = np.argwhere(free[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]) + lo
        if len(found) or (np.all(lo == 0) and np.all(hi == shape)):
            break
        r *= 2
    if not len(found):
        return None
    d = float(np.min(np.linalg.norm(found + 0.5 - u, axis=1)))  # every nearer centre is within d
    lo = np.clip(np.floor(u - d - 0.5).astype(np.int64) - 1, 0, shape)
    hi = np.clip(np.ceil(u + d - 0.5).astype(np.int64) + 2, 0, shape)
    cand = np.vstack([found, np.argwhere(free[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]) + lo])
    return cand[int(np.argmin(np.linalg.norm(cand + 0.5 - u, axis=1)))]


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
