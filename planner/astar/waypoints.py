"""Waypoints from the grid polyline: line-of-sight shortcutting and the spacing of eq. 4c."""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit

from .grid import GridSpec
from .segments import SEGMENT_EPS, _segment_free


@njit(cache=True)
def _shortcut_kernel(occ, origin, cell, P, eps):  # type: ignore[no-untyped-def]
    """Indices of the polyline P kept by greedy line-of-sight shortcutting."""
    n = P.shape[0]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and _segment_free(occ, origin, cell, P[i], P[j + 1], eps):
            j += 1
        keep[m] = j
        m += 1
        i = j
    return keep[:m]


def _resample(grid: GridSpec, occ: np.ndarray, poly: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """Merge segments shorter than ``lower``, then split those longer than ``upper`` evenly."""
    keep = [poly[0]]
    for i in range(1, len(poly) - 1):
        if np.linalg.norm(poly[i] - keep[-1]) < lower and _segment_free(
            occ, grid.origin, grid.cell, keep[-1], poly[i + 1], SEGMENT_EPS
        ):
            continue  # drop poly[i]: the chord to the next vertex is free
        keep.append(poly[i])
    goal = poly[-1]
    while (
        len(keep) >= 2
        and np.linalg.norm(goal - keep[-1]) < lower
        and _segment_free(occ, grid.origin, grid.cell, keep[-2], goal, SEGMENT_EPS)
    ):
        keep.pop()  # merge the final segment backwards
    keep.append(goal)
    out = [keep[0]]
    for a, b in itertools.pairwise(keep):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / upper - 1e-9))
        out.extend(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.array(out)
