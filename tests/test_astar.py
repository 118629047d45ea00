"""Tests of planner.astar: optimality against an independent Dijkstra, the occupancy
clearance guarantee, waypoint spacing (eq. 4c), shortcutting, blocking checks and errors."""

from __future__ import annotations

import contextlib
import heapq
import itertools
import math
import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner.astar.search as astar_search
from planner.astar import (
    GridSpec,
    PathResult,
    astar,
    astar_reference,
    first_blocked,
    occupancy,
    path_blocked,
    plan_path,
)
from planner.errors import InObstacle, InvalidInput, NoPath, OutsideGrid, OutsideWorkspace
from planner.obstacles import KINDS, Obstacle, make_obstacle

FAST = settings(
    max_examples=30, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
NEIGHBOURS = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)])
SMALL = GridSpec(origin=np.array([0.1, -0.2, 0.05]), cell=0.02, shape=(20, 18, 16))
TOL = 1e-9


# ---------------------------------------------------------------------------------------- helpers


def dijkstra_cost(occ: np.ndarray, s: tuple, g: tuple) -> float:
    """Independent optimal cost (26-connected, Euclidean edge lengths) with no heuristic."""
    dist = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == g:
            return d
        if d > dist[u]:
            continue
        for off in NEIGHBOURS:
            v = tuple(int(x) for x in np.add(u, off))
            if all(0 <= v[i] < occ.shape[i] for i in range(3)) and not occ[v]:
                nd = d + float(np.linalg.norm(off))
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
    return math.inf


def cells_cost(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def check_cell_path(path: np.ndarray, occ: np.ndarray, s: tuple, g: tuple) -> None:
    assert path.ndim == 2 and path.shape[1] == 3
    assert tuple(path[0]) == s and tuple(path[-1]) == g
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1) == 1), "consecutive cells must be 26-neighbours"
    assert np.all(path >= 0) and np.all(path < occ.shape)
    assert not occ[tuple(path.T)].any(), "the path enters an occupied cell"


def random_obstacle(draw: st.DrawFn, grid: GridSpec, name: str) -> Obstacle:
    kind = draw(st.sampled_from(KINDS))
    lo, hi = grid.origin, grid.upper
    pos = [draw(st.floats(float(lo[i]), float(hi[i]))) for i in range(3)]
    quat = [draw(st.floats(-1.0, 1.0)) for _ in range(4)]
    if np.linalg.norm(quat) < 0.1:
        quat = [1.0, 0.0, 0.0, 0.0]
    dim = st.floats(0.005, 0.12)
    return make_obstacle(
        name,
        kind,
        pos,
        orientation=quat,
        size=[draw(dim) for _ in range(3)] if kind == "box" else None,
        radius=None if kind == "box" else draw(dim),
        length=draw(dim) if kind in ("cylinder", "capsule") else None,
    )


@st.composite
def scenes(draw: st.DrawFn) -> tuple[list[Obstacle], float]:
    n = draw(st.integers(1, 3))
    return [random_obstacle(draw, SMALL, f"o{i}") for i in range(n)], draw(st.floats(0.0, 0.06))


def min_distance(obstacles: list[Obstacle], points: np.ndarray) -> np.ndarray:
    return np.min([ob.distance(points) for ob in obstacles], axis=0)


def segment_samples(W: np.ndarray, n: int = 9) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None, None]
    return (W[:-1] + t * (W[1:] - W[:-1])).reshape(-1, 3)


def free_point(draw: st.DrawFn, grid: GridSpec, occ: np.ndarray) -> np.ndarray:
    free = np.argwhere(~occ)
    cell = free[draw(st.integers(0, len(free) - 1))]
    frac = np.array([draw(st.floats(0.001, 0.999)) for _ in range(3)])
    return grid.origin + (cell + frac) * grid.cell


# ---------------------------------------------------------------------------------------- GridSpec


def test_default_grid_is_the_papers_cube() -> None:
    g = GridSpec()
    assert g.shape == (50, 50, 50) and g.cell == 0.02
    np.testing.assert_allclose(g.origin, [-0.1, -0.4, 0.0])
    np.testing.assert_allclose(g.upper, [0.9, 0.6, 1.0])
    assert g == GridSpec(origin=np.array([-0.1, -0.4, 0.0])) and hash(g) == hash(GridSpec())


@FAST
@given(
    st.lists(st.integers(0, 15), min_size=3, max_size=3),
    st.lists(st.floats(0.001, 0.999), min_size=3, max_size=3),
)
def test_index_center_roundtrip(idx: list[int], frac: list[float]) -> None:
    i = np.array(idx)
    c = SMALL.center_of(i)
    assert SMALL.index_of(c).tolist() == idx
    p = SMALL.origin + (i + np.array(frac)) * SMALL.cell
    assert SMALL.index_of(p[None])[0].tolist() == idx
    assert bool(SMALL.contains(p))


def test_contains_bounds() -> None:
    pts = np.array([SMALL.origin, SMALL.upper, SMALL.upper - 1e-9, SMALL.origin - [1e-9, 0, 0]])
    assert SMALL.contains(pts).tolist() == [True, False, True, False]


@pytest.mark.parametrize(
    "kwargs",
    [{"cell": 0.0}, {"cell": float("nan")}, {"shape": (0, 5, 5)}, {"shape": (5, 5)}, {"origin": [0, 0]}],
)
def test_gridspec_rejects_bad_values(kwargs: dict) -> None:
    with pytest.raises(InvalidInput):
        GridSpec(**kwargs)


def test_index_of_rejects_nan_and_shape() -> None:
    with pytest.raises(InvalidInput, match="points"):
        SMALL.index_of(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(InvalidInput, match="points"):
        SMALL.index_of(np.zeros((4, 2)))


# ---------------------------------------------------------------------------------------- A*


@st.composite
def random_grids(draw: st.DrawFn) -> tuple[np.ndarray, tuple, tuple]:
    shape = draw(st.sampled_from([(12, 12, 12), (9, 12, 6), (5, 7, 11)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    occ = rng.random(shape) < draw(st.floats(0.0, 0.5))
    s = tuple(int(rng.integers(0, n)) for n in shape)
    g = tuple(int(rng.integers(0, n)) for n in shape)
    occ[s] = occ[g] = False
    return occ, s, g


@contextlib.contextmanager
def flood_after(n: int) -> Iterator[None]:
    """Start the goal-region flood of the numba A* after n expansions (0: at once)."""
    old = astar_search.FLOOD_AFTER  # the search reads its own module's threshold
    astar_search.FLOOD_AFTER = n
    try:
        yield
    finally:
        astar_search.FLOOD_AFTER = old


@FAST
@given(random_grids(), st.sampled_from([0, 3, astar_search.FLOOD_AFTER]))
def test_astar_is_optimal_and_matches_reference(case: tuple[np.ndarray, tuple, tuple], flood: int) -> None:
    occ, s, g = case
    best = dijkstra_cost(occ, s, g)
    with flood_after(flood):
        if math.isinf(best):
            with pytest.raises(NoPath):
                astar(occ, np.array(s), np.array(g))
            with pytest.raises(NoPath):
                astar_reference(occ, np.array(s), np.array(g))
            return
        fast = astar(occ, np.array(s), np.array(g))
    ref = astar_reference(occ, np.array(s), np.array(g))
    for path in (fast, ref):
        check_cell_path(path, occ, s, g)
        assert cells_cost(path) == pytest.approx(best, abs=TOL)


def test_astar_cost_in_free_space_is_the_3d_octile_distance() -> None:
    occ = np.zeros((10, 9, 8), dtype=bool)
    path = astar(occ, np.array([0, 8, 1]), np.array([7, 2, 5]))
    d = sorted([7, 6, 4], reverse=True)
    expected = math.sqrt(3) * d[2] + math.sqrt(2) * (d[1] - d[2]) + (d[0] - d[1])
    assert cells_cost(path) == pytest.approx(expected, abs=TOL)
    assert len(astar(occ, np.array([3, 3, 3]), np.array([3, 3, 3]))) == 1


def enclosed_goal_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    occ = np.zeros((12, 12, 12), dtype=bool)
    occ[5:10, 5:10, 5:10] = True
    occ[6:9, 6:9, 6:9] = False  # a hollow shell: the inside is free but cut off
    return occ, np.array([1, 1, 1]), np.array([7, 7, 7])


def test_enclosed_goal_raises_no_path() -> None:
    occ, s, g = enclosed_goal_grid()
    with pytest.raises(NoPath, match="cut off"):
        astar(occ, s, g)
    with pytest.raises(NoPath):
        astar_reference(occ, s, g)
    grid = GridSpec(origin=np.zeros(3), cell=0.02, shape=(12, 12, 12))
    with pytest.raises(NoPath):
        plan_path(grid, occ, grid.center_of(s), grid.center_of(g))


def test_unreachable_goal_is_found_from_the_smaller_region() -> None:
    occ = np.zeros((40, 40, 40), dtype=bool)
    occ[30:35, 30:35, 30:35] = True
    occ[31:34, 31:34, 31:34] = False  # a pocket of 27 free cells
    with pytest.raises(NoPath, match="the goal's free region has only 27 cells"):
        astar(occ, np.array([1, 1, 1]), np.array([32, 32, 32]))
    with pytest.raises(NoPath, match="only 27 free cells are reachable from the start"):
        astar(occ, np.array([32, 32, 32]), np.array([1, 1, 1]))
    with flood_after(10**9), pytest.raises(NoPath, match=f"only {40**3 - 125} free cells are reachable"):
        astar(occ, np.array([1, 1, 1]), np.array([32, 32, 32]))  # without the flood: the whole grid


@pytest.mark.parametrize("limit", [0, 10**9])
def test_reused_and_fresh_search_arrays_give_optimal_paths(
    monkeypatch: pytest.MonkeyPatch, limit: int
) -> None:
    """The thread's search arrays are reused across grids of other sizes (limit 10**9) or made anew
    (limit 0); either way every search is optimal or a correct NoPath, with and without the flood."""
    monkeypatch.setattr(astar_search, "SCRATCH_MAX_CELLS", limit)
    rng = np.random.default_rng(11)
    for shape in [(12, 9, 7), (5, 5, 5), (20, 3, 11), (12, 9, 7)]:
        for flood in (0, 10**9):
            occ = rng.random(shape) < 0.35
            free = np.argwhere(~occ)
            s, g = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2, replace=False))
            expected = dijkstra_cost(occ, s, g)
            with flood_after(flood):
                if math.isinf(expected):
                    with pytest.raises(NoPath):
                        astar(occ, np.array(s), np.array(g))
                else:
                    path = astar(occ, np.array(s), np.array(g))
                    check_cell_path(path, occ, s, g)
                    assert cells_cost(path) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("flood", [0, 5, 10**9])
def test_goal_at_the_end_of_a_tunnel(flood: int) -> None:
    occ = np.ones((30, 5, 5), dtype=bool)
    occ[:, 2, 2] = False  # one free cell wide: the flood queue never holds more than one cell
    occ[0:3, 0:5, 0:5] = False
    with flood_after(flood):
        path = astar(occ, np.array([0, 0, 0]), np.array([29, 2, 2]))
    check_cell_path(path, occ, (0, 0, 0), (29, 2, 2))


def test_astar_rejects_bad_cells() -> None:
    occ = np.zeros((6, 6, 6), dtype=bool)
    occ[2, 2, 2] = True
    with pytest.raises(OutsideGrid, match="outside"):
        astar(occ, np.array([0, 0, 6]), np.array([1, 1, 1]))
    with pytest.raises(
        InObstacle, match=r"occupied cell; nearest free cell: \[(1|2|3), (1|2|3), (1|2|3)\]"
    ) as err:
        astar(occ, np.array([1, 1, 1]), np.array([2, 2, 2]))
    assert err.value.cell.tolist() == [2, 2, 2] and err.value.nearest_free is None  # no metres known
    assert err.value.nearest_cell is not None and not occ[tuple(err.value.nearest_cell)]
    with pytest.raises(InvalidInput, match="start_idx"):
        astar(occ, np.array([0.5, 0, 0]), np.array([1, 1, 1]))
    with pytest.raises(InvalidInput, match="occupied"):
        astar(occ.astype(float), np.array([0, 0, 0]), np.array([1, 1, 1]))


# ---------------------------------------------------------------------------------------- occupancy


@FAST
@given(scenes())
def test_occupancy_clearance_guarantee(scene: tuple[list[Obstacle], float]) -> None:
    obstacles, margin = scene
    occ = occupancy(SMALL, obstacles, margin)
    # equals the brute-force rule on every cell (the bounding-box culling loses nothing)
    all_idx = np.argwhere(np.ones(SMALL.shape, dtype=bool))
    brute = min_distance(obstacles, SMALL.center_of(all_idx)) <= margin + SMALL.cell * math.sqrt(3) / 2
    assert np.array_equal(occ.reshape(-1), brute)
    free = np.argwhere(~occ)
    if len(free) == 0:
        return
    # every corner of every free cell
    corners = np.array(list(itertools.product((0, 1), repeat=3)))
    pts = [(SMALL.origin + (free[:, None, :] + corners) * SMALL.cell).reshape(-1, 3)]
    # points on segments between the centres of 26-adjacent free cells
    for off in NEIGHBOURS[:13]:
        nb = free + off
        ok = np.all((nb >= 0) & (nb < SMALL.shape), axis=1)
        a, b = free[ok], nb[ok]
        both = ~occ[tuple(b.T)]
        a, b = SMALL.center_of(a[both]), SMALL.center_of(b[both])
        for t in (0.0, 0.2, 0.5, 0.77):
            pts.append(a + t * (b - a))
    assert np.all(min_distance(obstacles, np.vstack(pts)) > margin - 1e-12)


@FAST
@given(scenes(), st.floats(0.0, 0.4), st.sampled_from([0.01, 0.02, 0.037]))
def test_occupancy_kernel_equals_brute_force_with_wide_margins(
    scene: tuple[list[Obstacle], float], margin: float, cell: float
) -> None:
    """The column kernel (ternary and binary searches per z column) marks exactly the cells whose
    centres the numpy distance puts within the threshold, also when the grown shape spans the grid."""
    obstacles, _ = scene
    grid = GridSpec(origin=SMALL.origin, cell=cell, shape=(17, 11, 29))
    occ = occupancy(grid, obstacles, margin)
    d = min_distance(obstacles, grid.center_of(np.argwhere(np.ones(grid.shape, dtype=bool))))
    threshold = margin + cell * math.sqrt(3) / 2
    clear = np.abs(d - threshold) > 1e-12  # a centre on the threshold may round either way
    assert np.array_equal(occ.reshape(-1)[clear], (d <= threshold)[clear])


def test_occupancy_threshold_is_the_half_diagonal() -> None:
    grid = GridSpec(origin=np.zeros(3), cell=0.02, shape=(20, 3, 3))
    margin, r = 0.032, 0.05  # threshold = margin + 0.01·√3 = 0.0493 m from the surface
    sphere = make_obstacle("s", "sphere", (-0.005, 0.03, 0.03), radius=r)  # on the axis of cells (i, 1, 1)
    occ = occupancy(grid, [sphere], margin)
    from_centre = 0.01 + 0.02 * np.arange(20) + 0.005  # 0.015, 0.035, ..., 0.095, 0.115, ...
    assert np.array_equal(occ[:, 1, 1], from_centre - r <= margin + 0.01 * math.sqrt(3))
    assert occ[4, 1, 1] and not occ[5, 1, 1]  # 0.045 m from the surface: inside √3/2 but not 1/2 cell


def test_occupancy_rejects_bad_input() -> None:
    with pytest.raises(InvalidInput, match="inflation_m"):
        occupancy(SMALL, [], -0.01)
    with pytest.raises(InvalidInput, match="Obstacle"):
        occupancy(SMALL, ["box"], 0.0)  # type: ignore[list-item]
    assert not occupancy(SMALL, [], 0.05).any()


# ---------------------------------------------------------------------------------------- plan_path

BOX_GRID = GridSpec(origin=np.zeros(3), cell=0.02, shape=(24, 24, 16))


@st.composite
def box_problems(draw: st.DrawFn) -> tuple[list[Obstacle], np.ndarray, np.ndarray, np.ndarray]:
    centre = [draw(st.floats(0.15, 0.33)), draw(st.floats(0.15, 0.33)), draw(st.floats(0.08, 0.24))]
    size = [draw(st.floats(0.02, 0.3)), draw(st.floats(0.02, 0.1)), draw(st.floats(0.02, 0.1))]
    obstacles = [make_obstacle("box", "box", centre, size=size)]
    occ = occupancy(BOX_GRID, obstacles, 0.03)
    return obstacles, occ, free_point(draw, BOX_GRID, occ), free_point(draw, BOX_GRID, occ)


def check_short_step_is_documented(res: PathResult, occ: np.ndarray, k: int) -> None:
    """A step shorter than delta_lower must be one of the exceptions plan_path documents."""
    W, C = res.waypoints, res.cells
    if len(W) == 2:  # start and goal closer than delta_lower, or a refused merge at both ends
        return
    g = BOX_GRID
    if k == 0:  # first step kept short: the start cell centre stayed because the chord is blocked
        assert np.allclose(W[1], g.center_of(C[0]))
        assert first_blocked(g, occ, np.array([W[0], g.center_of(C[1])])) is not None
    else:
        assert k == len(W) - 2, f"an interior step {k} is shorter than delta_lower"
        assert np.allclose(W[-2], g.center_of(C[-1]))
        assert first_blocked(g, occ, np.array([g.center_of(C[-2]), W[-1]])) is not None


@FAST
@given(box_problems())
def test_plan_path_waypoints_spacing_and_clearance(problem: tuple) -> None:
    obstacles, occ, start, goal = problem
    res = plan_path(BOX_GRID, occ, start, goal)
    W = res.waypoints
    assert np.array_equal(W[0], start) and np.array_equal(W[-1], goal)
    check_cell_path(res.cells, occ, tuple(BOX_GRID.index_of(start)), tuple(BOX_GRID.index_of(goal)))
    steps = np.linalg.norm(np.diff(W, axis=0), axis=1)
    assert np.all(steps <= BOX_GRID.cell * (1 + TOL))
    for k in np.flatnonzero(steps < BOX_GRID.cell / 2 * (1 - TOL)):
        check_short_step_is_documented(res, occ, int(k))
    assert res.length_m == pytest.approx(steps.sum())
    grid_poly = np.vstack([start, BOX_GRID.center_of(res.cells), goal])
    assert res.length_m <= cells_cost(grid_poly) + TOL  # merging only cuts corners
    assert first_blocked(BOX_GRID, occ, W) is None
    assert np.all(min_distance(obstacles, segment_samples(W)) > 0.03 - 1e-12)
    assert res.expanded >= len(res.cells) and res.time_ms > 0

    short = plan_path(BOX_GRID, occ, start, goal, shortcut=True)
    Ws = short.waypoints
    assert np.array_equal(Ws[0], start) and np.array_equal(Ws[-1], goal)
    assert short.length_m <= res.length_m + TOL
    assert np.all(np.linalg.norm(np.diff(Ws, axis=0), axis=1) <= BOX_GRID.cell * (1 + TOL))
    assert first_blocked(BOX_GRID, occ, Ws) is None
    assert np.all(min_distance(obstacles, segment_samples(Ws, 25)) > 0.03 - 1e-12)


@FAST
@given(
    st.lists(st.floats(0.0, 0.4799), min_size=6, max_size=6),
    st.floats(0.01, 0.06),
    st.floats(0.0, 1.0),
)
def test_spacing_bounds_in_free_space(coords: list[float], upper: float, ratio: float) -> None:
    occ = np.zeros(BOX_GRID.shape, dtype=bool)
    start, goal = np.array(coords[:3]), np.array(coords[3:])
    goal[2] = min(goal[2], 0.3199)
    start[2] = min(start[2], 0.3199)
    lower = ratio * upper / 2
    res = plan_path(BOX_GRID, occ, start, goal, delta_lower=lower, delta_upper=upper)
    steps = np.linalg.norm(np.diff(res.waypoints, axis=0), axis=1)
    assert np.array_equal(res.waypoints[0], start) and np.array_equal(res.waypoints[-1], goal)
    assert np.all(steps <= upper * (1 + TOL))
    if np.linalg.norm(goal - start) >= lower:
        assert np.all(steps >= lower * (1 - TOL))
    else:
        assert len(res.waypoints) == 2


def test_merge_is_refused_when_its_chord_would_cross_an_occupied_cell() -> None:
    grid = GridSpec(origin=np.zeros(3), cell=0.02, shape=(12, 12, 12))
    occ = np.zeros(grid.shape, dtype=bool)
    occ[6, 5, 5] = occ[7, 8, 5] = True  # beside the diagonal (5,5,5) -> (8,8,5)
    h = grid.cell / 2
    start = grid.center_of(np.array([5, 5, 5])) + np.array([0.6, -0.6, 0.0]) * h  # 0.85 h from its centre
    goal = grid.center_of(np.array([8, 8, 5])) + np.array([-0.6, 0.6, 0.0]) * h
    res = plan_path(grid, occ, start, goal)
    assert res.cells.tolist() == [[5, 5, 5], [6, 6, 5], [7, 7, 5], [8, 8, 5]]
    W = res.waypoints
    # dropping the start (goal) cell centre would cut through cell (6,5,5) ((7,8,5)): both stay
    assert np.array_equal(W[1], grid.center_of(res.cells[0]))
    assert np.array_equal(W[-2], grid.center_of(res.cells[-1]))
    assert first_blocked(grid, occ, W) is None
    assert first_blocked(grid, occ, np.array([start, grid.center_of(res.cells[1])])) == 1
    free = np.zeros(grid.shape, dtype=bool)  # without those cells both merges are made
    merged = plan_path(grid, free, start, goal).waypoints
    assert np.all(np.linalg.norm(np.diff(merged, axis=0), axis=1) >= h - TOL)


def test_paper_scene_path_is_free_and_matches_the_reference() -> None:
    from benchmarks.astar import GOAL_M, INFLATION_M, START_M, scene

    grid = GridSpec()
    obstacles = scene()
    occ = occupancy(grid, obstacles, INFLATION_M)
    res = plan_path(grid, occ, START_M, GOAL_M)
    # diagonal steps are split at cell edges: those waypoints lie on free cells' faces
    assert first_blocked(grid, occ, res.waypoints) is None
    assert np.all(min_distance(obstacles, segment_samples(res.waypoints)) > INFLATION_M)
    ref = astar_reference(occ, grid.index_of(START_M), grid.index_of(GOAL_M))
    assert cells_cost(res.cells) == pytest.approx(cells_cost(ref), abs=TOL)


def test_shortcut_straightens_a_free_diagonal() -> None:
    occ = np.zeros(BOX_GRID.shape, dtype=bool)
    start, goal = np.array([0.011, 0.013, 0.017]), np.array([0.4, 0.25, 0.09])
    plain = plan_path(BOX_GRID, occ, start, goal)
    short = plan_path(BOX_GRID, occ, start, goal, shortcut=True)
    assert short.length_m == pytest.approx(np.linalg.norm(goal - start), abs=1e-12)
    assert plain.length_m > short.length_m + 0.01


def test_plan_path_errors_name_the_nearest_free_cell() -> None:
    box = make_obstacle("box", "box", (0.2, 0.2, 0.16), size=(0.1, 0.1, 0.1))
    occ = occupancy(BOX_GRID, [box], 0.03)
    free = np.argwhere(~occ)

    def nearest(p: np.ndarray) -> float:
        return float(np.min(np.linalg.norm(BOX_GRID.center_of(free) - p, axis=1)))

    goal = np.array([0.05, 0.05, 0.05])
    p = np.array([0.21, 0.19, 0.17])
    with pytest.raises(InObstacle, match="occupied cell") as err:
        plan_path(BOX_GRID, occ, p, goal)
    msg = str(err.value)
    assert "start_m" in msg and err.value.name == "start_m"
    found = re.search(r"nearest free cell centre: \[([^\]]+)\] m", msg)
    assert found is not None
    c = np.array([float(v) for v in found.group(1).split(",")])
    np.testing.assert_allclose(c, err.value.nearest_free, atol=1e-4)
    assert not occ[tuple(BOX_GRID.index_of(c))] and occ[tuple(err.value.cell)]
    assert np.linalg.norm(c - p) == pytest.approx(nearest(p), abs=1e-4)
    outside = np.array([0.61, -0.1, 0.2])
    with pytest.raises(OutsideWorkspace, match="outside the planning workspace") as out:
        plan_path(BOX_GRID, occ, outside, goal)
    assert "start_m" in str(out.value) and "x in [0.000, 0.480)" in str(out.value)
    np.testing.assert_allclose(out.value.lower, BOX_GRID.origin)
    np.testing.assert_allclose(out.value.upper, BOX_GRID.upper)
    np.testing.assert_allclose(out.value.point, outside)
    with pytest.raises(InObstacle, match="goal_m"):
        plan_path(BOX_GRID, occ, goal, np.array([0.2, 0.2, 0.16]))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"start_m": np.array([0.1, np.nan, 0.1])}, "start_m"),
        ({"goal_m": np.array([0.1, 0.1])}, "goal_m"),
        ({"goal_m": np.array([0.1, np.inf, 0.1])}, "goal_m"),
        ({"occupied": np.zeros((3, 3, 3), dtype=bool)}, "occupied"),
        ({"delta_lower": 0.015}, "delta_lower"),
        ({"delta_upper": -1.0}, "delta_upper"),
    ],
)
def test_plan_path_rejects_invalid_input(kwargs: dict, name: str) -> None:
    args: dict[str, Any] = {
        "occupied": np.zeros(BOX_GRID.shape, dtype=bool),
        "start_m": np.array([0.05, 0.05, 0.05]),
        "goal_m": np.array([0.3, 0.3, 0.2]),
    }
    args.update(kwargs)
    with pytest.raises(InvalidInput, match=name):
        plan_path(BOX_GRID, **args)


def test_start_equal_to_goal() -> None:
    occ = np.zeros(BOX_GRID.shape, dtype=bool)
    p = np.array([0.1, 0.1, 0.1])  # exactly on a cell face
    res = plan_path(BOX_GRID, occ, p, p)
    assert res.waypoints.shape == (2, 3) and res.length_m == 0.0


# ---------------------------------------------------------------------------------------- blocking


def test_first_blocked_finds_a_new_obstacle_on_the_path() -> None:
    occ = np.zeros(BOX_GRID.shape, dtype=bool)
    start, goal = np.array([0.03, 0.24, 0.1]), np.array([0.45, 0.24, 0.1])
    W = plan_path(BOX_GRID, occ, start, goal).waypoints
    assert first_blocked(BOX_GRID, occ, W) is None and not path_blocked(BOX_GRID, occ, W)
    person = make_obstacle("arm", "sphere", (0.24, 0.24, 0.1), radius=0.03)
    new = occupancy(BOX_GRID, [person], 0.02)
    k = first_blocked(BOX_GRID, new, W)
    assert k is not None and path_blocked(BOX_GRID, new, W)
    assert first_blocked(BOX_GRID, new, W[:k]) is None  # everything before it is still free
    hit = W[k - 1] + np.linspace(0, 1, 101)[:, None] * (W[k] - W[k - 1])
    assert new[tuple(BOX_GRID.index_of(hit).T)].any()
    assert first_blocked(BOX_GRID, new, W, from_index=len(W) - 3) is None  # already past it
    assert first_blocked(BOX_GRID, new, W, from_index=len(W)) is None
    with pytest.raises(InvalidInput, match="from_index"):
        first_blocked(BOX_GRID, new, W, from_index=-1)


def test_first_blocked_outside_the_grid() -> None:
    occ = np.zeros(BOX_GRID.shape, dtype=bool)
    W = np.array([[0.1, 0.1, 0.1], [0.2, 0.1, 0.1], [0.5, 0.1, 0.1], [0.2, 0.2, 0.2]])
    assert first_blocked(BOX_GRID, occ, W) == 2
    assert first_blocked(BOX_GRID, occ, W, from_index=2) == 2
    assert first_blocked(BOX_GRID, occ, W, from_index=3) is None


def test_points_and_segments_on_cell_faces_count_for_both_cells() -> None:
    grid = GridSpec(origin=np.zeros(3), cell=0.25, shape=(4, 4, 4))  # faces are exact binary numbers
    occ = np.zeros(grid.shape, dtype=bool)
    occ[2, :, 1] = True  # the cells above the face x = 0.5 in the layer z in [0.25, 0.5)
    on_face = np.array([[0.5, 0.375, 0.375]])
    assert first_blocked(grid, occ, on_face) is None  # cell (1, 1, 1) below the face is free
    along_face = np.array([[0.5, 0.3, 0.375], [0.5, 0.9, 0.375]])
    assert first_blocked(grid, occ, along_face) is None
    occ[1, 2, 1] = True  # now both sides of the face are blocked for y in [0.5, 0.75)
    assert first_blocked(grid, occ, along_face) == 1
    occ[1, 1, 1] = True
    assert first_blocked(grid, occ, on_face) == 0


@FAST
@given(scenes(), st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_free_segments_keep_the_clearance(scene: tuple[list[Obstacle], float], u: list[float]) -> None:
    obstacles, margin = scene
    occ = occupancy(SMALL, obstacles, margin)
    a = SMALL.origin + np.array(u[:3]) * (SMALL.upper - SMALL.origin) * 0.9999
    b = SMALL.origin + np.array(u[3:]) * (SMALL.upper - SMALL.origin) * 0.9999
    samples = a + np.linspace(0.0, 1.0, 2001)[:, None] * (b - a)
    blocked = first_blocked(SMALL, occ, np.array([a, b])) is not None
    if occ[tuple(SMALL.index_of(samples[1:-1]).T)].any() or occ[tuple(SMALL.index_of(a))]:
        assert blocked
    if not blocked:
        assert np.all(min_distance(obstacles, samples) > margin - 1e-12)


# ---------------------------------------------------------------------------------------- benchmark


def test_benchmark_runs_quick() -> None:
    from benchmarks.astar import run

    out = run(quick=True)
    assert out["suite"] == "astar"
    m = out["metrics"]
    for key in (
        "time_ms_median",
        "time_ms_p99",
        "fine_time_ms_median",
        "fine_time_ms_p99",
        "reference_time_ms_median",
        "speedup_vs_reference",
        "occupancy_ms_median",
        "compile_s",
        "path_length_m",
    ):
        assert math.isfinite(m[key]) and m[key] > 0, key
    assert m["reference_cost_matches"]
