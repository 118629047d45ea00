"""The occupancy grid of inflated obstacles, with its clearance guarantee.

The cells are marked by a compiled kernel (:func:`_mark_kernel`) column by column: an
obstacle grown by a margin is convex, so along each z column of cells its occupied cells are
one run, found from the column's signed-distance minimum (a ternary search: the signed
distance to a convex solid is convex along a line) and two binary searches for the run's
ends, about 3 log2(nz) distance evaluations per column instead of nz.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numba import njit

from planner.errors import InvalidInput
from planner.geometry import point_box_signed, point_cylinder_signed
from planner.obstacles import Obstacle

from .grid import GridSpec, _grid

_KIND = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3}


@njit(cache=True, inline="always")
def _signed(kind, lx, ly, lz, p0, p1, p2):  # type: ignore[no-untyped-def]
    """Signed distance [m] from the local point l to the solid (``Obstacle.distance``'s formulas)."""
    if kind == 0:
        return point_box_signed(lx, ly, lz, p0, p1, p2)
    if kind == 1:
        return math.sqrt(lx * lx + ly * ly + lz * lz) - p0
    if kind == 2:
        return point_cylinder_signed(lx, ly, lz, p0, p1)
    cz = lz - min(max(lz, -p1), p1)
    return math.sqrt(lx * lx + ly * ly + cz * cz) - p0


@njit(cache=True, inline="always")
def _column_f(kind, params, pos, R, x, y, z):  # type: ignore[no-untyped-def]
    dx, dy, dz = x - pos[0], y - pos[1], z - pos[2]
    lx = dx * R[0, 0] + dy * R[1, 0] + dz * R[2, 0]
    ly = dx * R[0, 1] + dy * R[1, 1] + dz * R[2, 1]
    lz = dx * R[0, 2] + dy * R[1, 2] + dz * R[2, 2]
    return _signed(kind, lx, ly, lz, params[0], params[1], params[2])


@njit(cache=True)
def _mark_kernel(occ, kind, params, pos, R, origin, cell, lo, hi, threshold):  # type: ignore[no-untyped-def]
    """Set ``occ[i, j, k]`` for every cell of the index box [lo, hi) whose centre is within ``threshold``.

    occ (nx, ny, nz) bool, modified in place; kind the ``_KIND`` code; params (3,) the half sizes
    (box), radius and half length (cylinder, capsule) or radius (sphere); pos (3,) [m]; R (3, 3)
    base_R_obstacle; origin (3,) [m]; cell [m]; lo, hi (3,) int64; threshold [m].
    """
    z0 = origin[2] + 0.5 * cell
    for i in range(lo[0], hi[0]):
        x = origin[0] + (i + 0.5) * cell
        for j in range(lo[1], hi[1]):
            y = origin[1] + (j + 0.5) * cell
            a, b = lo[2], hi[2] - 1
            while b - a > 2:  # ternary search for the column's minimum (convex in k)
                m1 = a + (b - a) // 3
                m2 = b - (b - a) // 3
                if _column_f(kind, params, pos, R, x, y, z0 + m1 * cell) <= _column_f(
                    kind, params, pos, R, x, y, z0 + m2 * cell
                ):
                    b = m2
                else:
                    a = m1
            kmin, fmin = a, _column_f(kind, params, pos, R, x, y, z0 + a * cell)
            for k in range(a + 1, b + 1):
                f = _column_f(kind, params, pos, R, x, y, z0 + k * cell)
                if f < fmin:
                    kmin, fmin = k, f
            if fmin > threshold:
                continue
            s, e = lo[2], kmin  # first occupied k: f is non-increasing up to kmin
            while s < e:
                m = (s + e) // 2
                if _column_f(kind, params, pos, R, x, y, z0 + m * cell) <= threshold:
                    e = m
                else:
                    s = m + 1
            first = s
            s, e = kmin, hi[2] - 1  # last occupied k: f is non-decreasing from kmin
            while s < e:
                m = (s + e + 1) // 2
                if _column_f(kind, params, pos, R, x, y, z0 + m * cell) <= threshold:
                    s = m
                else:
                    e = m - 1
            for k in range(first, s + 1):
                occ[i, j, k] = True


def _params(ob: Obstacle) -> np.ndarray:
    if ob.kind == "box":
        return np.asarray(ob.size, dtype=np.float64) / 2.0
    return np.array([ob.radius, ob.length / 2.0, 0.0])


def occupancy(grid: GridSpec, obstacles: Iterable[Obstacle], inflation_m: float) -> np.ndarray:
    """Occupancy grid of obstacles grown by a safety margin.

    A cell is occupied when its centre is within ``inflation_m + cell·√3/2`` of an
    obstacle. Guarantee: every point of a free cell, and every straight segment between the
    centres of two 26-adjacent free cells, is farther than ``inflation_m`` from every
    obstacle (distance is 1-Lipschitz; a closed cell is within half its diagonal of its
    centre). The distance is evaluated only on the cells of the world-axis box around each
    obstacle's bounding sphere (``bounding_radius``) grown by that threshold, cut down to
    the box around the shape's own-frame extents (``half_extents + radius``, rotated) when
    that is smaller, and there column by column (see the module docstring).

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
        _mark_kernel(
            occ,
            _KIND[ob.kind],
            _params(ob),
            np.ascontiguousarray(ob.position, dtype=np.float64),
            np.ascontiguousarray(ob.rotation, dtype=np.float64),
            grid.origin,
            grid.cell,
            lo,
            hi,
            threshold,
        )
    return occ
