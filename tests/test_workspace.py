"""Tests of the robot's workspace and its A* grid (planner.robot's ``workspace``, ``GridSpec.covering``,
``planner.workspace_grid``), the nearest free cell against brute force, and the two endpoint errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner import (
    GridSpec,
    InObstacle,
    InvalidInput,
    OutsideGrid,
    OutsideWorkspace,
    load_robot,
    tool_position,
    workspace_grid,
)
from planner.astar import nearest_free_cell, occupancy, plan_path
from planner.obstacles import make_obstacle

FAST = settings(
    max_examples=40, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
ROBOTS = ("ur5e", "ur10e")


def _above_plane_tool_points(name: str, seed: int, n: int = 20_000) -> np.ndarray:
    """(M, 3) [m] tool points of random configurations whose tool point is above the mounting plane."""
    robot = load_robot(name)
    q = np.random.default_rng(seed).uniform(robot.lower, robot.upper, (n, 6))
    p = tool_position(robot, q)
    return p[p[:, 2] >= robot.mounting_plane_z]


@pytest.mark.parametrize("name", ROBOTS)
@FAST
@given(seed=st.integers(0, 2**32 - 1))
def test_workspace_grid_holds_every_tool_point_above_the_plane(name: str, seed: int) -> None:
    robot = load_robot(name)
    p = _above_plane_tool_points(name, seed)
    assert len(p) > 1000
    lo, hi = robot.workspace
    assert np.all(p >= lo) and np.all(p <= hi)
    for cell in (0.02, 0.01, 0.05):
        assert np.all(workspace_grid(robot, cell).contains(p))


@pytest.mark.parametrize("name", ROBOTS)
def test_reach_is_tight_to_a_few_centimetres(name: str) -> None:
    """reach_m is a bound the arm nearly attains: a seeded hill climb on the tool's distance from the
    shoulder comes within 3 cm of reach + tool offset (joint 1 turns that pose to any azimuth and
    joint 2 tilts the arm's plane up, so the box's sides and top are as tight)."""
    robot = load_robot(name)
    shoulder = np.array([0.0, 0.0, (robot.joint_origin[0] @ robot.joint_origin[1])[2, 3]])
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (20_000, 6))
    for it in range(12):
        d = np.linalg.norm(tool_position(robot, q) - shoulder, axis=1)
        best = q[np.argsort(d)[-200:]]
        q = np.repeat(best, 100, axis=0) + rng.normal(0.0, 0.3 / (it + 1), (20_000, 6))
    assert robot.reach + robot.tool_offset - 0.03 < d.max() <= robot.reach + robot.tool_offset
    assert robot.workspace[0, 2] == robot.mounting_plane_z


def test_ur5e_reach_and_workspace() -> None:
    robot = load_robot("ur5e")
    assert robot.reach == 0.97 and robot.describe()["reach_m"] == 0.97
    r = 0.97 + 0.17  # reach + tool offset
    np.testing.assert_allclose(robot.workspace, [[-r, -r, 0.0], [r, r, 0.1625 + r]])
    grid = workspace_grid(robot)
    assert grid.cell == 0.02 and grid.shape == (115, 115, 66)
    np.testing.assert_allclose(grid.origin, [-1.14, -1.14, 0.0], atol=1e-12)
    # a longer tool grows the box
    assert np.all(load_robot("ur5e", tool_offset=0.3).workspace[1] > robot.workspace[1])


def test_the_ur_home_pose_facing_minus_x_is_inside_the_default_grid() -> None:
    """The issue's case: the paper's 1 m cube did not hold the tool at q = (0, -90, 90, -90, -90, 0) deg."""
    robot = load_robot("ur5e")
    p = tool_position(robot, np.array([0, -1.57, 1.57, -1.57, -1.57, 0]))[0]
    assert not GridSpec().contains(p)
    assert workspace_grid(robot).contains(p)


@FAST
@given(
    lo=arrays(float, 3, elements=st.floats(-2, 2)),
    size=arrays(float, 3, elements=st.floats(0, 1)),
    cell=st.sampled_from([0.01, 0.02, 0.05, 0.03]),
)
def test_covering_is_the_smallest_lattice_grid_holding_the_box(lo, size, cell) -> None:
    hi = lo + size
    g = GridSpec.covering(lo, hi, cell)
    corners = np.array([[(lo, hi)[b >> i & 1][i] for i in range(3)] for b in range(8)])
    assert np.all(g.contains(corners))
    k = g.origin / cell
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)  # faces on the lattice of the cell
    # one cell fewer on any side would drop a corner
    assert np.all(g.origin + cell > lo - 1e-9) and np.all(g.upper - cell <= hi + 1e-9)


def test_covering_refuses_bad_boxes() -> None:
    with pytest.raises(InvalidInput, match="below lower"):
        GridSpec.covering(np.ones(3), np.zeros(3), 0.02)
    with pytest.raises(InvalidInput, match="cell"):
        GridSpec.covering(np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(InvalidInput, match="finite"):
        GridSpec.covering(np.array([0, np.nan, 0]), np.ones(3), 0.02)


def test_a_narrower_grid_must_lie_inside_the_workspace() -> None:
    robot = load_robot("ur5e")
    cube = workspace_grid(robot, 0.02, (-0.1, -0.4, 0.0), (50, 50, 50))  # the paper's cube fits
    assert cube == GridSpec()
    assert workspace_grid(robot).holds(cube)
    with pytest.raises(InvalidInput, match="beyond ur5e's workspace grid"):
        workspace_grid(robot, 0.02, (0.5, 0.0, 0.0), (50, 10, 10))  # to x = 1.5 m
    with pytest.raises(InvalidInput, match="beyond"):
        workspace_grid(robot, 0.02, (0.0, 0.0, -0.1), (10, 10, 10))  # below the mounting plane
    with pytest.raises(InvalidInput, match="both origin"):
        workspace_grid(robot, 0.02, (0.0, 0.0, 0.0), None)


# ------------------------------------------------------------------------------ nearest free cell


@settings(max_examples=150, derandomize=True, deadline=None)
@given(
    occ=arrays(bool, st.tuples(st.integers(1, 7), st.integers(1, 7), st.integers(1, 7))),
    u=arrays(float, 3, elements=st.floats(-3, 10)),
)
def test_nearest_free_cell_against_brute_force(occ: np.ndarray, u: np.ndarray) -> None:
    """Free, and no other free cell's centre is nearer (ties: equally near); None only when none is free."""
    grid = GridSpec(origin=np.array([0.1, -0.2, 0.3]), cell=0.05, shape=occ.shape)
    p = grid.origin + u * grid.cell
    got = nearest_free_cell(grid, occ, p)
    free = np.argwhere(~occ)
    if len(free) == 0:
        assert got is None
        return
    assert got is not None
    idx = grid.index_of(got)
    np.testing.assert_allclose(grid.center_of(idx), got, atol=1e-12)
    assert not occ[tuple(idx)]
    best = np.min(np.linalg.norm(grid.center_of(free) - p, axis=1))
    assert np.linalg.norm(got - p) <= best + 1e-12


def test_nearest_free_cell_from_deep_inside_a_large_obstacle() -> None:
    grid = GridSpec(origin=np.zeros(3), cell=0.02, shape=(60, 60, 60))
    occ = np.ones(grid.shape, dtype=bool)
    occ[59, 0, 59] = False  # one free cell, far away in a corner
    got = nearest_free_cell(grid, occ, np.array([0.3, 0.6, 0.1]))
    np.testing.assert_allclose(got, grid.center_of(np.array([59, 0, 59])))
    assert nearest_free_cell(grid, np.ones(grid.shape, dtype=bool), np.array([0.3, 0.6, 0.1])) is None


# ------------------------------------------------------------------------------ the two errors


def test_outside_workspace_and_in_obstacle_are_told_apart() -> None:
    robot = load_robot("ur5e")
    grid = workspace_grid(robot)
    box = make_obstacle("box", "box", (0.45, 0.25, 0.4), size=(0.3, 0.1, 0.1))
    occ = occupancy(grid, [box], 0.07)
    start = np.array([0.42, 0.1, 0.6])
    with pytest.raises(OutsideWorkspace) as out:
        plan_path(grid, occ, start, np.array([1.5, 0.0, 0.3]))
    assert not isinstance(out.value, InObstacle) and isinstance(out.value, OutsideGrid | InvalidInput)
    assert out.value.body_fields() == {
        "point": [1.5, 0.0, 0.3],
        "workspace": {"lower": [-1.14, -1.14, 0.0], "upper": [1.16, 1.16, 1.32]},
    }
    with pytest.raises(InObstacle) as inside:
        plan_path(grid, occ, start, np.array([0.45, 0.25, 0.44]))
    assert not isinstance(inside.value, OutsideWorkspace)
    fields = inside.value.body_fields()
    assert fields["point"] == [0.45, 0.25, 0.44] and occ[tuple(fields["cell"])]
    near = np.array(fields["nearest_free"])
    assert not occ[tuple(grid.index_of(near))]
    free = grid.center_of(np.argwhere(~occ))
    best = np.min(np.linalg.norm(free - [0.45, 0.25, 0.44], axis=1))
    assert np.linalg.norm(near - [0.45, 0.25, 0.44]) == pytest.approx(best, abs=1e-4)
    assert "lies in occupied cell" in str(inside.value) and "nearest free cell centre" in str(inside.value)


def test_planner_warm_up_loads_the_grid_kernels() -> None:
    """In a fresh process, HybridPlanner.warm_up loads the occupancy, A* and nearest-free-cell kernels
    (a tick whose tool is in an inflated cell reaches the last), so no control tick compiles them."""
    import ast
    import subprocess
    import sys

    kernels = [
        ("planner.astar.occupancy", "_mark_kernel"),
        ("planner.astar.search", "_astar_kernel"),
        ("planner.astar.endpoints", "_nearest_free_kernel"),
    ]
    code = (
        "import importlib\n"
        "from planner import HybridPlanner, build_database\n"
        "db = build_database('ur5e', step_deg=12.0, cell=0.02)\n"
        f"names = {kernels!r}\n"
        "loaded = lambda: [k for m, k in names if getattr(importlib.import_module(m), k).signatures]\n"
        "before = loaded()\n"
        "HybridPlanner(db.robot, db).warm_up()\n"
        "print(repr((before, loaded())))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    before, after = ast.literal_eval(out.stdout.strip().splitlines()[-1])
    assert before == [] and after == [k for _, k in kernels]
