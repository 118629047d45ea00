"""Start and goal cells: the nearest free cell, and checks that name it when an endpoint is blocked."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput, OutsideGrid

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
        near = _nearest_free_index(occupied, idx + 0.5)
        hint = "the grid has no free cell" if near is None else f"nearest free cell: {near.tolist()}"
        raise OutsideGrid(f"{name} cell {idx.tolist()} is occupied; {hint}")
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


def _endpoint(name: str, grid: GridSpec, occupied: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Cell index (3,) of a start or goal position, or :class:`OutsideGrid`."""
    idx = grid.index_of(p)
    inside = bool(grid.contains(p))
    if inside and not occupied[tuple(idx)]:
        return idx
    near = _nearest_free_index(occupied, (p - grid.origin) / grid.cell)
    hint = (
        "the grid has no free cell"
        if near is None
        else f"nearest free cell centre: {np.round(grid.center_of(near), 4).tolist()} m"
    )
    where = (
        "is outside the grid"
        if not inside
        else f"lies in occupied cell {idx.tolist()} (an inflated obstacle)"
    )
    raise OutsideGrid(f"{name} {np.round(p, 4).tolist()} m {where}; {hint}; grid: {grid.describe()}")
