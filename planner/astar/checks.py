"""Input checks shared by the A* entry points: positions and the occupancy array."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput, check_finite


def _points(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 3:
        raise InvalidInput(f"{name} must have shape (M, 3) or (3,) [m], got shape {arr.shape}")
    check_finite(name, arr)
    return arr.reshape(-1, 3)


def _point(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise InvalidInput(f"{name} must have shape (3,) [m], got shape {arr.shape}")
    check_finite(name, arr)
    return arr


def _occupied(value: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    if (
        not isinstance(value, np.ndarray)
        or value.dtype != np.bool_
        or value.ndim != 3
        or min(value.shape) < 1
    ):
        got = f"{value.dtype} array of shape {value.shape}" if isinstance(value, np.ndarray) else type(value)
        raise InvalidInput(f"occupied must be a 3-D bool array (nx, ny, nz), got {got}")
    if shape is not None and value.shape != shape:
        raise InvalidInput(f"occupied has shape {value.shape}, but the grid has shape {shape}")
    return np.ascontiguousarray(value)
