"""Building a database: sweep joints 2..5 on the grid, prune, and bin by (rho, z) sub-cell.

The sweep runs on the factored tables (:mod:`planner.kinematics.factored`): one compiled pass
computes every configuration's sub-cell key (or -1 when a pruning rule drops it), then a
parallel counting sort (per-block histograms, prefix sums, stable scatter) writes the kept
configurations, grouped by sub-cell, as uint8 grid indices, next to their stored tool-point
(rho, z) and azimuth (see :mod:`planner.database.query` for how a query uses them).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numba import njit, prange

from planner.errors import InvalidInput
from planner.kinematics.factored import SweepTables, _tool_point, sweep_tables
from planner.robot import RobotModel, load_robot

from .core import ConfigurationDatabase
from .header import DEFAULT_CELL_M, DEFAULT_STEP_DEG, DEFAULT_SUBCELLS, PRUNE_RULES, DatabaseHeader
from .pruning import PruneTables, _pruned_by, prune_tables

log = logging.getLogger(__name__)


@njit(parallel=True, cache=True)
def _extent_kernel(A, b):  # type: ignore[no-untyped-def]
    """Per (theta2, theta3) row: max rho, min z, max z over all (theta4, theta5)."""
    m = A.shape[0]
    out = np.empty((m, 3))
    for i23 in prange(m):
        rmax, zmin, zmax = 0.0, np.inf, -np.inf
        for i45 in range(b.shape[0]):
            px, py, pz = _tool_point(A, b, i23, i45)
            rmax = max(rmax, math.sqrt(px * px + py * py))
            zmin = min(zmin, pz)
            zmax = max(zmax, pz)
        out[i23, 0], out[i23, 1], out[i23, 2] = rmax, zmin, zmax
    return out


@njit(inline="always")
def _fine_key(px, py, pz, fine, S, z0, n_rho, n_z):  # type: ignore[no-untyped-def]
    """Sub-cell key of a tool point: cell (ir, iz) of side zeta, then sub-cell (sr, sz) of side zeta / S.

    key = ((ir * n_z + iz) * S + sr) * S + sz, so every zeta cell's S x S sub-cells are contiguous.
    """
    fr = min(max(math.floor(math.sqrt(px * px + py * py) / fine), 0), n_rho * S - 1)
    fz = min(max(math.floor((pz - z0) / fine), 0), n_z * S - 1)
    return (((fr // S) * n_z + fz // S) * S + fr % S) * S + fz % S


@njit(parallel=True, cache=True)
def _key_kernel(
    A, b, keys, r0, r1, fine, S, z0, n_rho, n_z, stats, counts, do_plane, do_self, do_singular, pt
):  # type: ignore[no-untyped-def]
    """Cell key of every configuration of rows [r0, r1) (-1 = pruned).

    Per row: ``stats`` (max rho, min z, max z) of the survivors, ``counts`` removed per rule.
    """
    m = b.shape[0]
    for i23 in prange(r0, r1):
        base = i23 * m
        rmax, zmin, zmax = -np.inf, np.inf, -np.inf
        c0, c1, c2 = 0, 0, 0
        for i45 in range(m):
            rule = _pruned_by(A, b, i23, i45, do_plane, do_self, do_singular, pt)
            if rule != 0:
                keys[base + i45] = -1
                if rule == 1:
                    c0 += 1
                elif rule == 2:
                    c1 += 1
                else:
                    c2 += 1
                continue
            px, py, pz = _tool_point(A, b, i23, i45)
            keys[base + i45] = _fine_key(px, py, pz, fine, S, z0, n_rho, n_z)
            rmax = max(rmax, math.sqrt(px * px + py * py))
            zmin = min(zmin, pz)
            zmax = max(zmax, pz)
        stats[i23, 0], stats[i23, 1], stats[i23, 2] = rmax, zmin, zmax
        counts[i23, 0], counts[i23, 1], counts[i23, 2] = c0, c1, c2


@njit(parallel=True, cache=True)
def _histogram_kernel(keys, n_cells, n_blocks):  # type: ignore[no-untyped-def]
    """Counts (n_blocks, n_cells) of keys per contiguous block of the sweep."""
    N = keys.size
    hist = np.zeros((n_blocks, n_cells), dtype=np.int32)
    for blk in prange(n_blocks):
        lo, hi = blk * N // n_blocks, (blk + 1) * N // n_blocks
        h = hist[blk]
        for i in range(lo, hi):
            k = keys[i]
            if k >= 0:
                h[k] += 1
    return hist


@njit(parallel=True, cache=True)
def _scatter_kernel(keys, cursor, n, out):  # type: ignore[no-untyped-def]
    """Stable counting-sort scatter: configuration i goes to ``cursor[block, key]`` (then +1).

    Configurations are written as grid indices (i2, i3, i4, i5) with
    i = ((i2 * n + i3) * n + i4) * n + i5.
    """
    N = keys.size
    n_blocks = cursor.shape[0]
    for blk in prange(n_blocks):
        lo, hi = blk * N // n_blocks, (blk + 1) * N // n_blocks
        cur = cursor[blk]
        for i in range(lo, hi):
            k = keys[i]
            if k >= 0:
                pos = cur[k]
                cur[k] = pos + 1
                i5 = i % n
                r = i // n
                i4 = r % n
                r //= n
                out[pos, 0] = r // n
                out[pos, 1] = r % n
                out[pos, 2] = i4
                out[pos, 3] = i5


@njit(parallel=True, cache=True)
def _position_kernel(configs, sub_start, A, b, n, SS, n_z, z0, zeta, quantum, offsets, psi):  # type: ignore[no-untyped-def]
    """Each stored configuration's tool-point (rho, z) as int32 offsets from its zeta cell's
    centre in units of ``quantum``, and its azimuth psi = atan2(py, px), in storage order.

    Returns the largest |stored - float64| position difference [m] per zeta cell.
    """
    n_cells = (sub_start.size - 1) // SS
    worst = np.zeros(n_cells)
    for cell in prange(n_cells):
        centre_r = (cell // n_z + 0.5) * zeta  # the query's expressions
        centre_z = z0 + (cell % n_z + 0.5) * zeta
        w = 0.0
        for k in range(sub_start[cell * SS], sub_start[(cell + 1) * SS]):
            i23 = configs[k, 0] * n + configs[k, 1]
            i45 = configs[k, 2] * n + configs[k, 3]
            px, py, pz = _tool_point(A, b, i23, i45)
            rho = math.sqrt(px * px + py * py)  # as the key kernel and the query
            ur = min(max(math.floor((rho - centre_r) / quantum + 0.5), -2147483648), 2147483647)
            uz = min(max(math.floor((pz - centre_z) / quantum + 0.5), -2147483648), 2147483647)
            offsets[0, k] = ur
            offsets[1, k] = uz
            w = max(w, abs(centre_r + ur * quantum - rho), abs(centre_z + uz * quantum - pz))
            psi[k] = math.atan2(py, px)
        worst[cell] = w
    return worst


def _resolve_robot(robot: str | RobotModel) -> RobotModel:
    if isinstance(robot, RobotModel):
        return robot
    if isinstance(robot, str):
        return load_robot(robot)
    raise InvalidInput(f"robot must be a robot name or a RobotModel; got {type(robot).__name__}")


def _check_cell(cell: float) -> float:
    if not (isinstance(cell, int | float) and math.isfinite(cell) and 1e-4 <= cell <= 1.0):
        raise InvalidInput(f"cell (zeta) must be a finite length in [1e-4, 1] m; got {cell!r}")
    return float(cell)


@dataclass(frozen=True)
class _BinGrid:
    """The (rho, z) binning: cells of side ``cell`` [m] split into ``subcells`` x ``subcells``.

    One empty cell of margin on every side; ``z0`` [m], the grid's lowest z, is a multiple of
    the cell side.
    """

    cell: float
    z0: float
    n_rho: int
    n_z: int
    subcells: int

    @property
    def fine(self) -> float:
        """Sub-cell side [m]."""
        return self.cell / self.subcells

    @property
    def n_sub(self) -> int:
        """Number of sub-cells."""
        return self.n_rho * self.n_z * self.subcells * self.subcells


def _bin_grid(tables: SweepTables, cell: float, subcells: int) -> _BinGrid:
    """The binning that covers every tool point of the sweep."""
    ext = _extent_kernel(tables.A, tables.b)
    z0 = math.floor(float(ext[:, 1].min()) / cell) * cell - cell
    n_rho = math.floor(float(ext[:, 0].max()) / cell) + 2
    n_z = math.floor((float(ext[:, 2].max()) - z0) / cell) + 2
    return _BinGrid(cell=cell, z0=z0, n_rho=n_rho, n_z=n_z, subcells=subcells)


def _sweep_keys(
    tables: SweepTables, grid: _BinGrid, prune: dict[str, bool], pt: PruneTables, bar: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every configuration's sub-cell key (-1 when pruned), in row blocks of 1 % of the sweep.

    Returns:
        keys (m^2,) int32, per-row stats (m, 3) [m] (max rho, min z, max z of the kept
        configurations; NaN rows have none) and per-row counts (m, 3) of the configurations
        each rule dropped, with m = n^2.
    """
    m = tables.n * tables.n
    pt_tuple = tuple(getattr(pt, f.name) for f in fields(pt))
    keys = np.empty(m * m, dtype=np.int32)
    stats = np.empty((m, 3))
    counts = np.zeros((m, 3), dtype=np.int64)
    rows_per_call = max(1, m // 100)
    for r0 in range(0, m, rows_per_call):
        r1 = min(m, r0 + rows_per_call)
        _key_kernel(
            tables.A, tables.b, keys, r0, r1, grid.fine, grid.subcells, grid.z0, grid.n_rho, grid.n_z,
            stats, counts, prune["plane"], prune["self"], prune["singular"], pt_tuple,
        )  # fmt: skip
        if bar is not None:
            bar.update((r1 - r0) * m)
    if bar is not None:
        bar.close()
    return keys, stats, counts


def _sort_by_subcell(keys: np.ndarray, n_sub: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Counting sort of the kept configurations by sub-cell: per-block histograms, prefix sums,
    stable scatter.

    Returns:
        configs (N, 4) uint8 grid indices of joints 2..5, grouped by sub-cell; sub_start
        (n_sub + 1,) int64, sub-cell s holding ``configs[sub_start[s]:sub_start[s + 1]]``; and
        the configurations per sub-cell (n_sub,) int64.
    """
    n_blocks = int(min(n * n, 16))
    hist = _histogram_kernel(keys, n_sub, n_blocks)
    per_sub = hist.sum(axis=0, dtype=np.int64)
    sub_start = np.zeros(n_sub + 1, dtype=np.int64)
    np.cumsum(per_sub, out=sub_start[1:])
    cursor = sub_start[:-1][None, :] + np.cumsum(hist, axis=0, dtype=np.int64) - hist
    del hist
    configs = np.empty((int(sub_start[-1]), 4), dtype=np.uint8)
    _scatter_kernel(keys, cursor, n, configs)
    return configs, sub_start, per_sub


def _stored_positions(
    configs: np.ndarray, sub_start: np.ndarray, tables: SweepTables, grid: _BinGrid, quantum: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stored tool-point offsets (2, N) int32 (rho, z in units of ``quantum`` [m] from their
    cell's centre), azimuths (N,) [rad] and each cell's worst rounding error [m]."""
    N = configs.shape[0]
    offsets = np.empty((2, N), dtype=np.int32)
    psi = np.empty(N)
    S = grid.subcells
    worst = _position_kernel(
        configs, sub_start, tables.A, tables.b, tables.n, S * S, grid.n_z, grid.z0, grid.cell, quantum,
        offsets, psi,
    )  # fmt: skip
    return offsets, psi, worst


def build_database(
    robot: str | RobotModel,
    step_deg: float = DEFAULT_STEP_DEG,
    cell: float = DEFAULT_CELL_M,
    *,
    prune_plane: bool = True,
    prune_self: bool = True,
    prune_singular: bool = True,
    progress: bool = False,
    subcells: int = DEFAULT_SUBCELLS,
) -> ConfigurationDatabase:
    """Sweep joints 2..5 on the grid (theta1 = theta6 = 0), prune, and bin by (rho, z), in memory.

    Args:
        robot: a robot name or model.
        step_deg: grid step eta [deg]; must divide 360.
        cell: tolerance zeta = cell side [m].
        prune_plane: drop configurations with a plane-checked capsule or the tool point below
            the mounting plane.
        prune_self: drop self-colliding configurations.
        prune_singular: drop configurations with |det J| below ``robot.singularity_det_min``.
        progress: show a tqdm progress bar.
        subcells: sub-cells per cell side (1..16); only a query-speed knob, results do not change.

    Raises:
        InvalidInput: a bad step, cell or subcells, or a robot whose joint 1 is not the base z axis.
    """
    model = _resolve_robot(robot)
    cell = _check_cell(cell)
    if not (isinstance(subcells, int) and 1 <= subcells <= 16):
        raise InvalidInput(f"subcells must be an integer in [1, 16]; got {subcells!r}")
    t_start = time.perf_counter()
    tables = sweep_tables(model, step_deg)
    n = tables.n
    swept = n**4
    prune = {"plane": bool(prune_plane), "self": bool(prune_self), "singular": bool(prune_singular)}
    pt = prune_tables(model, tables)
    grid = _bin_grid(tables, cell, subcells)
    bar = _progress_bar(progress, total=swept, desc=f"db {model.name} eta={step_deg:g}deg")
    keys, stats, counts = _sweep_keys(tables, grid, prune, pt, bar)
    pruned = dict(zip(PRUNE_RULES, (int(c) for c in counts.sum(axis=0)), strict=True))
    configs, sub_start, per_sub = _sort_by_subcell(keys, grid.n_sub, n)
    del keys
    N = configs.shape[0]
    S = grid.subcells
    quantum = cell / 2.0**32
    offsets, psi, worst = _stored_positions(configs, sub_start, tables, grid, quantum)
    alive = np.isfinite(stats[:, 0])  # rows with at least one survivor
    build_s = time.perf_counter() - t_start
    header = DatabaseHeader(
        robot=model.name,
        kinematics_hash=model.kinematics_hash,
        step_deg=float(step_deg),
        cell_m=cell,
        n_steps=n,
        tool_offset_m=float(model.tool_offset),
        prune=prune,
        pruned=pruned,
        swept=swept,
        configurations=N,
        z0_m=float(grid.z0),
        n_rho=int(grid.n_rho),
        n_z=int(grid.n_z),
        subcells=S,
        rho_max_m=float(stats[alive, 0].max()) if N else 0.0,
        z_min_m=float(stats[alive, 1].min()) if N else 0.0,
        z_max_m=float(stats[alive, 2].max()) if N else 0.0,
        cells_nonempty=int(np.count_nonzero(per_sub.reshape(-1, S * S).sum(axis=1))),
        position_quantum_m=quantum,
        position_error_m=float(worst.max()),
        build_s=round(build_s, 3),
        created_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
    for a in (configs, sub_start, offsets, psi):
        a.setflags(write=False)
    log.info("built %s database: %d of %d configurations kept in %.1f s", model.name, N, swept, build_s)
    return ConfigurationDatabase(model, header, tables, configs, sub_start, offsets, psi)


def _progress_bar(enabled: bool, total: int, desc: str):  # type: ignore[no-untyped-def]
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="cfg", unit_scale=True, dynamic_ncols=True)
