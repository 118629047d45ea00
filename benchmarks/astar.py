"""Benchmark of the grid A* (numba) against the plain-Python reference, on the paper's scene.

The simulation of section V: start (0.42, 0.10, 0.26) m, a 0.3 x 0.1 x 0.1 m box (long side
along x) between it and a goal behind and below it, plus a capsule standing for a person's
arm over the box; obstacles inflated by 0.05 m. Coarse grid: the paper's 1 m cube of
0.02 m cells (50^3); fine grid: 0.01 m cells (100^3).

Workspace grids: the UR5e's whole workspace (``planner.workspace_grid``, the service's default
grid: 115 x 115 x 66 cells of 0.02 m) and the same box at 0.01 m (229 x 229 x 131), with the same
scene plus a standing person (a capsule grown by 0.05 m as well). Queries go between random
reachable tool points (FK of seeded random configurations, above the mounting plane, in free
cells), interleaved: each query a new pair. ``workspace_ms_*`` is a whole ``/path`` query
(occupancy build + ``plan_path``), ``workspace_search_ms_*`` the ``plan_path`` alone and
``workspace_occupancy_ms_median`` the build alone; ``_001`` names the 0.01 m grid.
"""

from __future__ import annotations

import time

import numpy as np

from planner.astar import GridSpec, astar, astar_reference, occupancy, plan_path
from planner.hybrid import workspace_grid
from planner.kinematics import tool_position
from planner.obstacles import Obstacle, make_obstacle
from planner.robot import load_robot

START_M = np.array([0.42, 0.10, 0.26])
GOAL_M = np.array([0.42, 0.40, 0.22])
INFLATION_M = 0.05


def scene() -> list[Obstacle]:
    """The box of the paper's simulation and a person's forearm (capsule along x) above it."""
    s45 = float(np.sqrt(0.5))
    return [
        make_obstacle("box", "box", (0.42, 0.25, 0.26), size=(0.3, 0.1, 0.1)),
        make_obstacle(
            "arm", "capsule", (0.42, 0.25, 0.42), orientation=(s45, 0.0, s45, 0.0), radius=0.04, length=0.3
        ),
    ]


def _person() -> Obstacle:
    return make_obstacle("person", "capsule", (0.3, -0.6, 0.8), radius=0.15, length=0.9, role="person")


def _random_pairs(grid: GridSpec, occ: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n, 2, 3) [m] start and goal pairs: reachable tool points in free cells of ``grid``."""
    robot = load_robot("ur5e")
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper, (20 * n, 6))
    p = tool_position(robot, q)
    p = p[(p[:, 2] > robot.mounting_plane_z + 0.05) & grid.contains(p)]
    p = p[~occ[tuple(grid.index_of(p).T)]]
    return p[: 2 * n].reshape(n, 2, 3)


def _workspace_times(grid: GridSpec, runs: int) -> dict[str, float]:
    """Whole queries, occupancy builds and searches [ms] between random pairs on ``grid``."""
    obstacles = [*scene(), _person()]
    occ = occupancy(grid, obstacles, INFLATION_M)
    pairs = _random_pairs(grid, occ, runs)
    plan_path(grid, occ, pairs[0, 0], pairs[0, 1])  # warm-up
    total, build, search = (np.empty(len(pairs)) for _ in range(3))
    for i, (a, b) in enumerate(pairs):
        t0 = time.perf_counter()
        occ_i = occupancy(grid, obstacles, INFLATION_M)
        t1 = time.perf_counter()
        plan_path(grid, occ_i, a, b)
        t2 = time.perf_counter()
        total[i], build[i], search[i] = (t2 - t0) * 1e3, (t1 - t0) * 1e3, (t2 - t1) * 1e3
    return {
        "ms_median": float(np.median(total)),
        "ms_p99": float(np.percentile(total, 99)),
        "search_ms_median": float(np.median(search)),
        "search_ms_p99": float(np.percentile(search, 99)),
        "occupancy_ms_median": float(np.median(build)),
        "cells": float(np.prod(grid.shape)),
    }


def _times_ms(fn, runs: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    out = np.empty(runs)
    for i in range(runs):
        t0 = time.perf_counter()
        fn()
        out[i] = (time.perf_counter() - t0) * 1e3
    return out


def run(quick: bool = False) -> dict:
    """Time A* on the coarse and the fine grid, and the reference on the coarse one.

    Args:
        quick: 10x fewer repetitions (for smoke tests).

    Returns:
        ``{"suite": "astar", "metrics": {...}}``; times [ms] unless the name says [s].
    """
    div = 10 if quick else 1
    obstacles = scene()
    coarse = GridSpec()
    fine = GridSpec(cell=0.01, shape=(100, 100, 100))

    occ = occupancy(coarse, obstacles, INFLATION_M)
    s, g = coarse.index_of(START_M), coarse.index_of(GOAL_M)
    t0 = time.perf_counter()
    path = astar(occ, s, g)  # first call: compile, or load from numba's cache
    compile_s = time.perf_counter() - t0
    plan_path(coarse, occ, START_M, GOAL_M, shortcut=True)  # warm up the other kernels
    for _ in range(5):
        astar(occ, s, g)
    coarse_ms = _times_ms(lambda: astar(occ, s, g), 200 // div)
    occ_ms = _times_ms(lambda: occupancy(coarse, obstacles, INFLATION_M), 200 // div)
    ref_ms = _times_ms(lambda: astar_reference(occ, s, g), max(2, 20 // div))
    ref_path = astar_reference(occ, s, g)
    result = plan_path(coarse, occ, START_M, GOAL_M)

    occ_fine = occupancy(fine, obstacles, INFLATION_M)
    sf, gf = fine.index_of(START_M), fine.index_of(GOAL_M)
    astar(occ_fine, sf, gf)
    fine_ms = _times_ms(lambda: astar(occ_fine, sf, gf), max(5, 50 // div))

    def cells_length(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    ref_median = float(np.median(ref_ms))
    robot = load_robot("ur5e")
    workspace = _workspace_times(workspace_grid(robot), max(20, 200 // div))
    workspace_001 = _workspace_times(workspace_grid(robot, 0.01), max(10, 100 // div))
    return {
        "suite": "astar",
        "metrics": {
            "time_ms_median": float(np.median(coarse_ms)),
            "time_ms_p99": float(np.percentile(coarse_ms, 99)),
            "fine_time_ms_median": float(np.median(fine_ms)),
            "fine_time_ms_p99": float(np.percentile(fine_ms, 99)),
            "reference_time_ms_median": ref_median,
            "speedup_vs_reference": ref_median / float(np.median(coarse_ms)),
            "occupancy_ms_median": float(np.median(occ_ms)),
            "compile_s": compile_s,
            "path_length_m": result.length_m,
            "reference_cost_matches": bool(abs(cells_length(path) - cells_length(ref_path)) < 1e-9),
            "expanded": result.expanded,
            **{f"workspace_{k}": v for k, v in workspace.items()},
            **{f"workspace_001_{k}": v for k, v in workspace_001.items()},
        },
    }


def main() -> None:
    """Print the metrics."""
    print(run())


if __name__ == "__main__":
    main()
