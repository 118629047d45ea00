"""The occupancy grid of inflated obstacles, with its clearance guarantee."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from planner.errors import InvalidInput
from planner.obstacles import Obstacle

from .grid import GridSpec, _grid


def occupancy(grid: GridSpec, obstacles: Iterable[Obstacle], inflation_m: float) -> np.ndarray:
    """Occupancy grid of obstacles grown by a safety margin.

    A cell is occupied when its centre is within ``inflation_m + cell·√3/2`` of an
    obstacle. Guarantee: every point of a free cell, and every straight segment between the
    centres of two 26-adjacent free cells, is farther than ``inflation_m`` from every
    obstacle (distance is 1-Lipschitz; a closed cell is within half its diagonal of its
    centre). ``Obstacle.distance`` is evaluated only on the cells of the world-axis box
    around each obstacle's bounding sphere (``bounding_radius``) grown by that threshold,
    cut down to the box around the shape's own-frame extents (``half_extents + radius``,
    rotated) when that is smaller.

    Args:
        grid: the grid.
        obstacles: obstacles in the base frame (static: use ``Obstacle.moved`` to predict).
        inflation_m: safety margin [m] >= 0.

    Returns:
        (nx, ny, nz) bool, True = occupied.

    Raises:
        InvalidInput: a negative or non-finite margin, or an item that is not an Obstacle.
    """
    grid = _grid(grid)
    margin = float(inflation_m)
    if not math.isfinite(margin) or margin < 0.0:
        raise InvalidInput(f"inflation_m must be a finite margin >= 0 [m], got {inflation_m!r}")
    occ = np.zeros(grid.shape, dtype=bool)
    threshold = margin + grid.cell * math.sqrt(3.0) / 2.0
    shape = np.asarray(grid.shape)
    for ob in obstacles:
        if not isinstance(ob, Obstacle):
            raise InvalidInput(f"obstacles must be Obstacle instances, got {type(ob).__name__}")
        # cells whose centres may be within the threshold: the bounding sphere and the
        # world-axis box around the shape's own box (half_extents + radius), both grown
        core = np.abs(ob.rotation) @ (ob.half_extents + ob.radius)
        reach = np.minimum(core, ob.bounding_radius) + threshold
        lo = np.clip(
            np.floor((ob.position - reach - grid.origin) / grid.cell - 0.5).astype(np.int64), 0, shape
        )
        hi = np.clip(
            np.ceil((ob.position + reach - grid.origin) / grid.cell - 0.5).astype(np.int64) + 1, 0, shape
        )
        if np.any(hi <= lo):
            continue
        axes = [grid.origin[a] + (np.arange(lo[a], hi[a]) + 0.5) * grid.cell for a in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        near = ob.distance(centres).reshape(tuple(hi - lo)) <= threshold
        occ[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] |= near
    return occ
