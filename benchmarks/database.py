"""Benchmark of the configuration database, next to the paper's own layout.

Ours: the theta1 = 0 sweep of joints 2..5 binned by (rho, z), pruned, 20 bytes per stored
configuration (:mod:`planner.database`: 4 grid indices, the tool point's (rho, z) as two
int32 offsets, its azimuth as a float64). The paper's (section V-A-2): the full five-joint
sweep binned in 3D cells of zeta over the box [0, 0.7]^3 m, every cell holding its
configurations. It is built here with plain numpy at eta = 8 deg (45^5 = 184.5 M
configurations); its size is what such a table needs with the encoding ours uses (a uint8 grid
index per joint: 5 bytes per stored configuration, plus an int64 offset per cell; with float32
angles it would be 4x that); its 4 deg size is extrapolated from the 8 deg count (x 2^5
configurations), not built. (The paper reports 6.9 GB at 4 deg, about 10 bytes per configuration
at the extrapolated count.)

Query timing: 10,000 reachable targets (the tool points of random stored configurations turned
by a random theta1), one query each after a warm-up, timed with ``perf_counter_ns``; then the
same queries with their joint angles (``query(x).q``, computed on first access); then the same
targets through :func:`reference_query` (the previous algorithm, which recomputes every
candidate from the factored tables and returns its angles at once) on the same database, so
that the numbers come from one run on one machine load. Each pass runs over all targets in turn, so neither finds the other's
data in the cache.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from planner import database as D
from planner import kinematics as K
from planner.kinematics.factored import _tool_point
from planner.robot import RobotModel, load_robot

# The waypoints of the paper's table VI [m].
PAPER_WAYPOINTS_M = ((0.40, 0.05, 0.25), (0.40, 0.20, 0.30), (0.40, 0.40, 0.24), (0.40, 0.40, 0.21))
PAPER_BOX_M = 0.7
PAPER_BYTES_PER_CONFIG = 5  # five uint8 grid indices, the encoding ours uses (4 per configuration)
PAPER_REPORTED_4DEG_BYTES = 6.9e9


def _reachable_targets(db: D.ConfigurationDatabase, count: int, rng: np.random.Generator) -> np.ndarray:
    """Tool points (count, 3) [m] of random stored configurations with a random theta1."""
    k = rng.integers(len(db), size=count)
    q = np.zeros((count, 6))
    q[:, 0] = rng.uniform(-np.pi, np.pi, count)
    q[:, 1:5] = db.configurations(k)
    return K.tool_position(db.robot, q)


def _time_queries(query: Callable[[np.ndarray], Any], targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-query time [us] and candidate count of ``query(x) -> candidates`` (anything with a length), after a warm-up."""
    for x in targets[:50]:
        query(x)
    us = np.empty(len(targets))
    counts = np.empty(len(targets), dtype=np.int64)
    clock = time.perf_counter_ns
    for i, x in enumerate(targets):
        t0 = clock()
        c = query(x)
        us[i] = (clock() - t0) / 1e3
        counts[i] = len(c)
    return us, counts


@njit(cache=True, error_model="numpy")
def _reference_kernel(configs, sub_start, A, b, n, step, fine, S, z0, n_rho, n_z, x, y, z, tol, slack):  # type: ignore[no-untyped-def]
    """Reference candidates (q (C, 5) [rad], error (C,) [m], positions in ``configs`` (C,)) within ``tol`` of (x, y, z).

    Visits the sub-cells (side ``fine`` = zeta / S) whose rectangle in (rho, z) comes within
    tol + slack of the target, recomputes each configuration's tool point from the tables,
    keeps those within tol (branch-free compaction) and turns them by theta1.
    """
    rho = math.sqrt(x * x + y * y)
    reach = tol + slack
    reach2 = reach * reach
    fr0 = max(math.floor((rho - reach) / fine), 0)
    fr1 = min(math.floor((rho + reach) / fine), n_rho * S - 1)
    fz0 = max(math.floor((z - reach - z0) / fine), 0)
    fz1 = min(math.floor((z + reach - z0) / fine), n_z * S - 1)
    total = 0
    for fr in range(fr0, fr1 + 1):
        dr = max(fr * fine - rho, rho - (fr + 1) * fine, 0.0)
        for fz in range(fz0, fz1 + 1):
            dz = max(z0 + fz * fine - z, z - (z0 + (fz + 1) * fine), 0.0)
            if dr * dr + dz * dz <= reach2:
                key = (((fr // S) * n_z + fz // S) * S + fr % S) * S + fz % S
                total += sub_start[key + 1] - sub_start[key]
    idx = np.empty(total, dtype=np.int64)
    e2 = np.empty(total)
    pxs = np.empty(total)
    pys = np.empty(total)
    count = 0
    tol2 = tol * tol
    for fr in range(fr0, fr1 + 1):
        dr = max(fr * fine - rho, rho - (fr + 1) * fine, 0.0)
        for fz in range(fz0, fz1 + 1):
            dz = max(z0 + fz * fine - z, z - (z0 + (fz + 1) * fine), 0.0)
            if dr * dr + dz * dz > reach2:
                continue
            key = (((fr // S) * n_z + fz // S) * S + fr % S) * S + fz % S
            for k in range(sub_start[key], sub_start[key + 1]):
                i23 = configs[k, 0] * n + configs[k, 1]
                i45 = configs[k, 2] * n + configs[k, 3]
                px, py, pz = _tool_point(A, b, i23, i45)
                er = math.sqrt(px * px + py * py) - rho
                ez = pz - z
                d2 = er * er + ez * ez
                idx[count] = k
                e2[count] = d2
                pxs[count] = px
                pys[count] = py
                count += d2 <= tol2
    phi = math.atan2(y, x)
    two_pi = 2.0 * math.pi
    err = np.empty(count)
    th = np.empty(count)
    for j in range(count):
        err[j] = math.sqrt(e2[j])
        t = phi - math.atan2(pys[j], pxs[j])  # in [-2 pi, 2 pi]
        t += two_pi if t < -math.pi else 0.0
        t -= two_pi if t >= math.pi else 0.0
        th[j] = t
    q = np.empty((count, 5))
    for j in range(count):
        k = idx[j]
        q[j, 0] = th[j]
        q[j, 1] = -math.pi + configs[k, 0] * step
        q[j, 2] = -math.pi + configs[k, 1] * step
        q[j, 3] = -math.pi + configs[k, 2] * step
        q[j, 4] = -math.pi + configs[k, 3] * step
    return q, err, idx[:count].copy()


def reference_query(
    db: D.ConfigurationDatabase, position: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The previous query algorithm, kept as the baseline of this benchmark and as the tests' oracle.

    It ignores the stored offsets and azimuths: every configuration in the sub-cells within
    zeta is recomputed from the factored tables (``db.tables``) and turned by
    theta1 = atan2(y, x) - atan2(py, px). Returns (q (C, 5) [rad], error (C,) [m], index (C,)).
    """
    x, y, z = (float(v) for v in np.asarray(position, dtype=np.float64))
    h, t = db.header, db.tables
    return _reference_kernel(
        db.configs, db.sub_start, t.A, t.b, t.n, t.step_rad, h.cell_m / h.subcells, h.subcells,
        h.z0_m, h.n_rho, h.n_z, x, y, z, h.cell_m, D.SEARCH_SLACK_M,
    )  # fmt: skip


def _fresh_warm_up_s(db: D.ConfigurationDatabase) -> float:
    """Seconds :meth:`~planner.database.ConfigurationDatabase.warm_up` takes in a new process
    (what the first query would cost without it: loading numba's cached kernel)."""
    code = (
        "import sys; from planner.database import load_database; "
        "db = load_database(sys.argv[1], robot=None, warm_up=False); print(db.warm_up())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(db.path)], check=True, capture_output=True, text=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def paper_layout(robot: RobotModel, step_deg: float, cell: float = D.DEFAULT_CELL_M) -> dict:
    """Build the paper's layout with plain numpy: every grid configuration of joints 1..5 whose
    tool point lies in [0, 0.7)^3 m, grouped by its 3D cell of side ``cell``.

    Returns sizes, counts and the build time [s]; ``cell_of(x)`` gives a position's cell id and
    ``counts`` the configurations per cell.
    """
    t0 = time.perf_counter()
    angles = D.grid_angles(step_deg)
    n = angles.size
    t = D.sweep_tables(robot, step_deg)  # theta1 = 0 factors; theta1 is applied below
    A = t.A
    R23, t23 = A[:, :9].reshape(-1, 3, 3), A[:, 9:]
    b = t.b[:, :3]
    side = round(PAPER_BOX_M / cell)
    cells_out, configs_out = [], []
    for i1, th1 in enumerate(angles):
        c, s = math.cos(th1), math.sin(th1)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        R = Rz @ R23  # (n^2, 3, 3)
        tt = t23 @ Rz.T
        p = np.einsum("aij,bj->abi", R, b) + tt[:, None, :]  # (n^2, n^2, 3)
        p = p.reshape(-1, 3)
        inside = np.all((p >= 0.0) & (p < PAPER_BOX_M), axis=1)
        idx = np.flatnonzero(inside)
        ijk = np.minimum((p[idx] / cell).astype(np.int64), side - 1)
        cells_out.append(((ijk[:, 0] * side + ijk[:, 1]) * side + ijk[:, 2]).astype(np.int32))
        configs_out.append((i1 * n**4 + idx).astype(np.int64))
    cells = np.concatenate(cells_out)
    configs = np.concatenate(configs_out)
    order = np.argsort(cells, kind="stable")
    configs = configs[order]  # the table: configurations grouped by cell
    counts = np.bincount(cells, minlength=side**3)
    build_s = time.perf_counter() - t0
    stored = int(configs.size)
    return {
        "build_s": build_s,
        "configurations": stored,
        "cells": int(np.count_nonzero(counts)),
        "bytes": stored * PAPER_BYTES_PER_CONFIG + (side**3 + 1) * 8,
        "counts": counts,
        "side": side,
        "cell": cell,
    }


def _paper_cell_count(layout: dict, x: tuple[float, float, float]) -> int:
    side, cell = layout["side"], layout["cell"]
    i, j, k = (min(int(v / cell), side - 1) for v in x)
    return int(layout["counts"][(i * side + j) * side + k])


def _build_and_measure(robot: RobotModel, step_deg: float, workdir: Path, **prune: bool) -> tuple:
    db = D.build_database(robot, step_deg, **prune)
    path = db.save(workdir / f"{robot.name}-{step_deg:g}-{len(prune)}.hpdb")
    loads = []
    for _ in range(3):
        t0 = time.perf_counter()
        loaded = D.load_database(path, robot, step_deg=step_deg)
        loads.append(time.perf_counter() - t0)
    return db, loaded, path.stat().st_size, float(np.median(loads))


def run(quick: bool = False) -> dict:
    """Build, save, load and query our database; build the paper's layout at 8 deg next to it.

    Args:
        quick: use eta = 8 deg for ours too (and 2,000 timed queries instead of 10,000).

    Returns:
        ``{"suite": "database", "metrics": {...}}``; times [s] or [us] as the names say, sizes [bytes].
    """
    robot = load_robot("ur5e")
    rng = np.random.default_rng(2024)
    step = 8.0 if quick else D.DEFAULT_STEP_DEG
    m: dict = {"step_deg": step, "cell_m": D.DEFAULT_CELL_M}
    D.build_database(robot, 30.0)  # compile (or load numba's cache) outside the timings

    with tempfile.TemporaryDirectory(prefix="hp-bench-db-") as tmp:
        work = Path(tmp)
        db, loaded, size, load_s = _build_and_measure(robot, step, work)
        h = db.header
        m.update(
            build_s=h.build_s,
            bytes=size,
            configurations=h.configurations,
            swept=h.swept,
            cells=h.cells_nonempty,
            load_s=load_s,
            pruned_plane=h.pruned["plane"],
            pruned_self=h.pruned["self"],
            pruned_singular=h.pruned["singular"],
        )
        targets = _reachable_targets(loaded, 2_000 if quick else 10_000, rng)
        us, counts = _time_queries(loaded.query, targets)
        q_us, _ = _time_queries(lambda x: loaded.query(x).q, targets)
        ref_us, ref_counts = _time_queries(lambda x: reference_query(loaded, x)[2], targets)
        if not np.array_equal(ref_counts, counts):
            raise AssertionError("the query and the reference algorithm disagree on the candidate counts")
        m.update(
            query_us_median=float(np.median(us)),
            query_us_p99=float(np.percentile(us, 99)),
            query_us_mean=float(np.mean(us)),
            queries=int(us.size),
            candidates_per_query_mean=float(counts.mean()),
            candidates_per_query_median=float(np.median(counts)),
            queries_without_candidates=int(np.count_nonzero(counts == 0)),
            query_with_q_us_median=float(np.median(q_us)),
            query_with_q_us_p99=float(np.percentile(q_us, 99)),
            reference_query_us_median=float(np.median(ref_us)),
            reference_query_us_p99=float(np.percentile(ref_us, 99)),
            warm_up_s_fresh_process=_fresh_warm_up_s(loaded),
        )
        m["waypoint_candidates"] = {str(w): len(loaded.query(w)) for w in PAPER_WAYPOINTS_M}

        # Ours at 8 deg (built again when the main run was at 4 deg), pruned and not.
        if step == 8.0:
            db8, size8 = db, size
        else:
            db8, _, size8, _ = _build_and_measure(robot, 8.0, work)
        raw8 = D.build_database(robot, 8.0, prune_plane=False, prune_self=False, prune_singular=False)
        m["ours_8deg"] = {
            "build_s": db8.header.build_s,
            "bytes": size8,
            "configurations": db8.header.configurations,
            "unpruned_configurations": raw8.header.configurations,
            "unpruned_bytes": raw8.nbytes(),
            "waypoint_candidates": {str(w): len(db8.query(w)) for w in PAPER_WAYPOINTS_M},
        }
        if step == D.DEFAULT_STEP_DEG:
            m["ours_4deg"] = {"build_s": h.build_s, "bytes": size, "configurations": h.configurations}
        del raw8

    paper = paper_layout(robot, 8.0)
    factor = 2**5  # (90 / 45)^5 configurations
    conf4 = paper["configurations"] * factor
    m["paper_8deg"] = {
        "build_s": paper["build_s"],
        "bytes": paper["bytes"],
        "configurations": paper["configurations"],
        "cells": paper["cells"],
        "bytes_per_configuration": PAPER_BYTES_PER_CONFIG,
        "bytes_float32": paper["configurations"] * 20 + (paper["side"] ** 3 + 1) * 8,
        "waypoint_cell_configurations": {str(w): _paper_cell_count(paper, w) for w in PAPER_WAYPOINTS_M},
    }
    m["paper_4deg"] = {
        "bytes": conf4 * PAPER_BYTES_PER_CONFIG + (paper["side"] ** 3 + 1) * 8,
        "configurations": conf4,
        "bytes_float32": conf4 * 20 + (paper["side"] ** 3 + 1) * 8,
        "paper_reported_bytes": PAPER_REPORTED_4DEG_BYTES,
        "how": "extrapolated from the 8 deg count (x 32), not built",
    }
    return {"suite": "database", "metrics": m}
