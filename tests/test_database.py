"""The configuration database: contract, completeness, pruning, storage, errors.

A coarse database (eta = 15 deg, 24^4 = 331,776 swept configurations) is built once per module;
every check against it uses independent numpy FK from ``planner.kinematics``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numba import njit

from planner import database as D
from planner import kinematics as K
from planner.database import fileformat
from planner.errors import DatabaseError, DatabaseMismatch, InvalidInput
from planner.geometry import segment_segment

STEP = 15.0
ZETA = 0.01


@pytest.fixture(scope="module")
def db(ur5e):
    return D.build_database(ur5e, STEP, ZETA)


@pytest.fixture(scope="module")
def raw_db(ur5e):
    """The same sweep with every pruning rule off."""
    return D.build_database(ur5e, STEP, ZETA, prune_plane=False, prune_self=False, prune_singular=False)


@pytest.fixture(scope="module")
def sweep(ur5e):
    """Independent FK of the whole coarse theta1 = 0 sweep: grid indices (N, 4) and rho, z (N,)."""
    n = D.grid_size(STEP)
    idx = np.stack(np.meshgrid(*[np.arange(n)] * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    q = np.zeros((idx.shape[0], 6))
    q[:, 1:5] = D.grid_angles(STEP)[idx]
    p = np.concatenate([K.tool_position(ur5e, q[i : i + 50_000]) for i in range(0, q.shape[0], 50_000)])
    return idx, np.hypot(p[:, 0], p[:, 1]), p[:, 2]


def _full_q(q5: np.ndarray) -> np.ndarray:
    q = np.zeros((q5.shape[0], 6))
    q[:, :5] = q5
    return q


def _flat(database) -> np.ndarray:
    """Sweep index ((i2 * n + i3) * n + i4) * n + i5 of every stored configuration."""
    n = database.tables.n
    c = database.configs.astype(np.int64)
    return ((c[:, 0] * n + c[:, 1]) * n + c[:, 2]) * n + c[:, 3]


def _stored_targets(ur5e, database, rng, count):
    """Tool positions of random stored configurations turned by a random theta1."""
    k = rng.integers(len(database), size=count)
    q5 = np.empty((count, 5))
    q5[:, 0] = rng.uniform(-np.pi, np.pi, count)
    q5[:, 1:] = database.configurations(k)
    return K.tool_position(ur5e, _full_q(q5)), q5


def test_tables_match_fk(ur5e, rng):
    t = D.sweep_tables(ur5e, STEP)
    n = t.n
    i23, i45 = rng.integers(n * n, size=200), rng.integers(n * n, size=200)
    q = np.zeros((200, 6))
    grid = D.grid_angles(STEP)
    q[:, 1], q[:, 2], q[:, 3], q[:, 4] = grid[i23 // n], grid[i23 % n], grid[i45 // n], grid[i45 % n]
    p = np.einsum("nij,nj->ni", t.A[i23, :9].reshape(-1, 3, 3), t.b[i45, :3]) + t.A[i23, 9:]
    np.testing.assert_allclose(p, K.tool_position(ur5e, q), atol=1e-12)


def test_grid_step_validation():
    assert D.grid_size(4.0) == 90
    for bad in (7.0, 0.0, -4.0, float("nan"), 1.0):
        with pytest.raises(InvalidInput, match="step_deg"):
            D.grid_size(bad)


def test_reachable_targets_within_zeta(ur5e, db, rng):
    X, q_src = _stored_targets(ur5e, db, rng, 1000)
    for x, q0 in zip(X, q_src, strict=True):
        c = db.query(x)
        assert len(c) > 0 and c.reason is None
        assert np.all(c.error <= ZETA)
        assert np.all(c.q >= -np.pi) and np.all(c.q < np.pi)
        fk_err = np.linalg.norm(K.tool_position(ur5e, _full_q(c.q)) - x, axis=1)
        assert np.all(fk_err <= ZETA + 1e-12)
        # Errors come from the stored int32 offsets: within error_bound (a few 1e-12 m).
        assert db.error_bound < 1e-11
        np.testing.assert_allclose(fk_err, c.error, rtol=0, atol=db.error_bound + 1e-13)
        # The configuration the target came from is among the candidates, theta1 recovered.
        d = np.abs(c.q - q0)
        d[:, 0] = np.minimum(d[:, 0], 2 * np.pi - d[:, 0])
        assert np.min(d.max(axis=1)) < 1e-9


def test_complete_against_brute_force(ur5e, db, raw_db, sweep, rng):
    idx, rho, z = sweep
    stored = np.zeros(idx.shape[0], dtype=bool)
    stored[_flat(db)] = True
    X, _ = _stored_targets(ur5e, db, rng, 60)
    X = np.concatenate([X, rng.uniform((-1, -1, -0.5), (1, 1, 1.2), (40, 3))])
    for database, keep in ((db, stored), (raw_db, np.ones_like(stored))):
        for x in X:
            e = np.hypot(rho - math.hypot(x[0], x[1]), z - x[2])
            expect = np.flatnonzero((e <= ZETA - 1e-12) & keep)
            border = np.flatnonzero((np.abs(e - ZETA) <= 1e-12) & keep)
            got = _flat(database)[database.query(x).index]
            assert np.setdiff1d(expect, got).size == 0
            assert np.setdiff1d(got, np.concatenate([expect, border])).size == 0


def _oracle_agrees(database, x) -> int:
    """The query equals the previous algorithm (every candidate recomputed from the tables)."""
    from benchmarks.database import reference_query

    c = database.query(x)
    q, err, idx = reference_query(database, x)
    a, b = np.argsort(c.index), np.argsort(idx)
    np.testing.assert_array_equal(c.index[a], idx[b])
    np.testing.assert_allclose(c.q[a], q[b], rtol=0, atol=1e-13)  # theta1 from the stored float64 azimuth
    np.testing.assert_allclose(c.error[a], err[b], rtol=0, atol=database.error_bound)
    return len(c)


def test_query_matches_the_recomputing_oracle(ur5e, db, raw_db, rng):
    X, _ = _stored_targets(ur5e, db, rng, 300)
    X = np.concatenate([X, rng.uniform((-1, -1, -0.5), (1, 1, 1.2), (100, 3))])
    for database in (db, raw_db):
        assert sum(_oracle_agrees(database, x) for x in X) > 0


def test_targets_at_zeta_from_a_stored_configuration_are_decided_exactly(raw_db, rng):
    """Targets a hair inside, on, and outside zeta of stored configurations: the stored int32
    offsets cannot decide these, the kernel falls back to the tables, as the oracle does."""
    t, n = raw_db.tables, raw_db.tables.n
    for k in rng.integers(len(raw_db), size=60):
        c = raw_db.configs[k].astype(np.int64)
        i23, i45 = c[0] * n + c[1], c[2] * n + c[3]
        p = t.A[i23, :9].reshape(3, 3) @ t.b[i45, :3] + t.A[i23, 9:]
        rho, a = math.hypot(p[0], p[1]), rng.uniform(0, 2 * np.pi)
        phi = rng.uniform(-np.pi, np.pi)
        for eps in (-3e-12, -1e-13, 0.0, 1e-13, 3e-12):
            r, z = rho + (ZETA + eps) * math.cos(a), p[2] + (ZETA + eps) * math.sin(a)
            x = np.array([r * math.cos(phi), r * math.sin(phi), z])
            _oracle_agrees(raw_db, x)
            hit = k in raw_db.query(x).index
            if eps < -1e-12:
                assert hit
            if eps > 1e-12:
                assert not hit


def test_stored_positions_and_azimuths_match_the_tables(db):
    h, t = db.header, db.tables
    n = t.n
    c = db.configs.astype(np.int64)
    i23, i45 = c[:, 0] * n + c[:, 1], c[:, 2] * n + c[:, 3]
    p = np.einsum("nij,nj->ni", t.A[i23, :9].reshape(-1, 3, 3), t.b[i45, :3]) + t.A[i23, 9:]
    rz = db.tool_rho_z()
    assert h.position_quantum_m == h.cell_m / 2**32
    assert h.position_error_m <= h.position_quantum_m  # about half a quantum
    np.testing.assert_allclose(rz[:, 0], np.hypot(p[:, 0], p[:, 1]), rtol=0, atol=h.position_error_m + 1e-15)
    np.testing.assert_allclose(rz[:, 1], p[:, 2], rtol=0, atol=h.position_error_m + 1e-15)
    np.testing.assert_allclose(db.psi, np.arctan2(p[:, 1], p[:, 0]), rtol=0, atol=1e-15)


def test_joint_angles_are_computed_once_on_first_access(ur5e, db, rng):
    X, _ = _stored_targets(ur5e, db, rng, 5)
    for x in X:
        c = db.query(x)
        assert len(c) > 0 and "q" not in c.__dict__  # len and index need no angles
        q = c.q
        assert c.q is q and q.shape == (len(c), 5) and q.dtype == np.float64 and not q.flags.writeable
        assert q.flags.c_contiguous
        np.testing.assert_array_equal(q[:, 1:], db.configurations(c.index))
        theta1 = np.arctan2(x[1], x[0]) - db.psi[c.index]
        np.testing.assert_allclose(q[:, 0], K.wrap_to_pi(theta1), rtol=0, atol=1e-15)


def test_warm_up_runs_the_kernel(db):
    assert 0.0 <= db.warm_up() < 60.0


def test_every_swept_configuration_is_stored_once_without_pruning(raw_db):
    n = D.grid_size(STEP)
    assert len(raw_db) == n**4
    c = raw_db.configs.astype(np.int64)
    flat = ((c[:, 0] * n + c[:, 1]) * n + c[:, 2]) * n + c[:, 3]
    assert np.unique(flat).size == n**4


def test_sub_cells_hold_their_configurations(db):
    h = db.header
    t = db.tables
    n, S = t.n, h.subcells
    c = db.configs.astype(np.int64)
    i23, i45 = c[:, 0] * n + c[:, 1], c[:, 2] * n + c[:, 3]
    p = np.einsum("nij,nj->ni", t.A[i23, :9].reshape(-1, 3, 3), t.b[i45, :3]) + t.A[i23, 9:]
    fine = h.cell_m / S
    fr = np.floor(np.hypot(p[:, 0], p[:, 1]) / fine).astype(np.int64)
    fz = np.floor((p[:, 2] - h.z0_m) / fine).astype(np.int64)
    key = (((fr // S) * h.n_z + fz // S) * S + fr % S) * S + fz % S
    expect = np.repeat(np.arange(h.n_rho * h.n_z * S * S), np.diff(db.sub_start))
    assert np.mean(key == expect) > 0.999999  # rounding at a border may differ; the search slack covers it
    assert db.sub_start[0] == 0 and db.sub_start[-1] == len(db) and np.all(np.diff(db.sub_start) >= 0)
    cells = np.diff(db.cell_start)
    assert cells.size == h.n_rho * h.n_z and np.count_nonzero(cells) == h.cells_nonempty


def test_sub_cells_do_not_change_results(ur5e, db, rng):
    coarse = D.build_database(ur5e, STEP, ZETA, subcells=1)
    X, _ = _stored_targets(ur5e, db, rng, 100)
    for x in X:
        a, b = db.query(x), coarse.query(x)
        np.testing.assert_array_equal(np.sort(_flat(db)[a.index]), np.sort(_flat(coarse)[b.index]))


@given(
    rho=st.floats(0.05, 0.9),
    z=st.floats(-0.5, 1.0),
    phi=st.floats(-math.pi, math.pi),
    dphi=st.floats(-math.pi, math.pi),
)
def test_turning_the_target_turns_theta1(db, rho, z, phi, dphi):
    a = db.query([rho * math.cos(phi), rho * math.sin(phi), z])
    b = db.query([rho * math.cos(phi + dphi), rho * math.sin(phi + dphi), z])
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_allclose(a.error, b.error, atol=1e-12)
    if len(a):
        d = K.wrap_to_pi(b.q[:, 0] - a.q[:, 0] - dphi)
        assert np.all(np.abs(d) < 1e-9)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0.3], [0, np.inf, 0.3], [0.1, 0.2], [[0.1, 0.2, 0.3]], "abc"])
def test_bad_position_raises(db, bad):
    with pytest.raises(InvalidInput, match="position"):
        db.query(bad)


def test_out_of_reach_is_empty_with_a_reason(db):
    c = db.query([1.5, 0.0, 0.3])
    assert len(c) == 0 and c.q.shape == (0, 5) and c.error.shape == (0,)
    assert c.reason is not None and "out of reach" in c.reason and "radius" in c.reason
    c = db.query([0.2, 0.0, 3.0])
    assert len(c) == 0 and "out of reach" in (c.reason or "") and "height" in (c.reason or "")
    # Inside the stored extents but in a hole (inside the base, where pruning left nothing).
    c = db.query([0.0, 0.0, 0.0])
    assert len(c) == 0 and "no stored configuration within zeta" in (c.reason or "")


def test_query_many_matches_query(db):
    P = np.array([[0.4, 0.05, 0.25], [0.4, 0.2, 0.3], [2.0, 0, 0]])
    many = db.query_many(P)
    for p, c in zip(P, many, strict=True):
        np.testing.assert_array_equal(c.index, db.query(p).index)
    with pytest.raises(InvalidInput, match="positions"):
        db.query_many(np.zeros(3))


# --- Pruning ------------------------------------------------------------------------------------


@njit(cache=True)
def _self_distance_margin(seg, radius, pairs):  # type: ignore[no-untyped-def]
    """min over pairs of (core distance - r1 - r2) for every configuration (N,)."""
    out = np.empty(seg.shape[0])
    for i in range(seg.shape[0]):
        best = np.inf
        for p in range(pairs.shape[0]):
            j, k = pairs[p, 0], pairs[p, 1]
            d = segment_segment(
                seg[i, j, 0, 0], seg[i, j, 0, 1], seg[i, j, 0, 2], seg[i, j, 1, 0], seg[i, j, 1, 1], seg[i, j, 1, 2],
                seg[i, k, 0, 0], seg[i, k, 0, 1], seg[i, k, 0, 2], seg[i, k, 1, 0], seg[i, k, 1, 1], seg[i, k, 1, 2],
            )  # fmt: skip
            best = min(best, d - radius[j] - radius[k])
        out[i] = best
    return out


def _capsule_plane_margin(robot, seg: np.ndarray) -> np.ndarray:
    """(N,) [m] height of the lowest plane-checked capsule point above the mounting plane."""
    low = seg[..., 2].min(axis=2) - robot.capsule_radius
    return low[:, robot.plane_checked].min(axis=1) - robot.mounting_plane_z


def _rule_margins(robot, q: np.ndarray) -> np.ndarray:
    """Independent pruning margins (N, 3) for full configurations q (N, 6): negative = pruned.

    Plane: lowest point of a plane-checked capsule or the tool point above the plane [m]; self: smallest capsule clearance [m];
    singular: |det J| - threshold [m^3], all from planner.kinematics and planner.geometry.
    """
    out = np.empty((q.shape[0], 3))
    for i in range(0, q.shape[0], 20_000):
        qi = q[i : i + 20_000]
        seg = K.capsule_segments(robot, qi)
        tool_z = K.tool_position(robot, qi)[:, 2]
        out[i : i + 20_000, 0] = np.minimum(
            _capsule_plane_margin(robot, seg), tool_z - robot.mounting_plane_z
        )
        out[i : i + 20_000, 1] = _self_distance_margin(seg, robot.capsule_radius, robot.self_pairs)
        out[i : i + 20_000, 2] = (
            np.abs(np.linalg.det(K.flange_jacobian(robot, qi))) - robot.singularity_det_min
        )
    return out


@pytest.fixture(scope="module")
def margins(ur5e, sweep):
    idx = sweep[0]
    q = np.zeros((idx.shape[0], 6))
    q[:, 1:5] = D.grid_angles(STEP)[idx]
    return _rule_margins(ur5e, q)


AMBIGUOUS = 1e-9  # margins this close to 0 may go either way between two correct implementations


@pytest.mark.parametrize("rule", [0, 1, 2])
def test_each_rule_matches_an_independent_check(ur5e, margins, rule):
    flags = dict.fromkeys(("prune_plane", "prune_self", "prune_singular"), False)
    flags[("prune_plane", "prune_self", "prune_singular")[rule]] = True
    single = D.build_database(ur5e, STEP, ZETA, **flags)
    stored = np.zeros(margins.shape[0], dtype=bool)
    stored[_flat(single)] = True
    clear = np.abs(margins[:, rule]) > AMBIGUOUS
    np.testing.assert_array_equal(stored[clear], margins[clear, rule] >= 0)
    assert 0 < np.count_nonzero(~stored) < stored.size  # the rule does something, not everything
    name = ("plane", "self", "singular")[rule]
    assert single.header.pruned[name] == stored.size - np.count_nonzero(stored)


def test_plane_rule_covers_the_tool_point(ur5e, db, raw_db, sweep):
    """The gripper capsule ends short of the tool point, so a configuration can keep every capsule
    above the mounting plane with the tool point below it: the plane rule drops those too."""
    idx, _, z = sweep
    low = np.flatnonzero(z < ur5e.mounting_plane_z - AMBIGUOUS)
    q = np.zeros((low.size, 6))
    q[:, 1:5] = D.grid_angles(STEP)[idx[low]]
    only_tool = low[_capsule_plane_margin(ur5e, K.capsule_segments(ur5e, q)) > AMBIGUOUS]
    assert only_tool.size > 0  # the case exists on this grid
    assert np.intersect1d(only_tool, _flat(db)).size == 0
    assert np.intersect1d(only_tool, _flat(raw_db)).size == only_tool.size
    plane_only = D.build_database(ur5e, STEP, ZETA, prune_self=False, prune_singular=False)
    assert np.intersect1d(only_tool, _flat(plane_only)).size == 0
    assert plane_only.header.pruned["plane"] == len(raw_db) - len(plane_only)
    t = plane_only.tables
    c = plane_only.configs.astype(np.int64)
    i23, i45 = c[:, 0] * t.n + c[:, 1], c[:, 2] * t.n + c[:, 3]
    stored_z = np.einsum("nj,nj->n", t.A[i23, 6:9], t.b[i45, :3]) + t.A[i23, 11]
    assert stored_z.min() >= ur5e.mounting_plane_z


def test_rules_apply_in_order_and_counts_add_up(db, margins):
    bad = margins < 0
    plane = bad[:, 0]
    self_ = bad[:, 1] & ~plane
    singular = bad[:, 2] & ~plane & ~bad[:, 1]
    h = db.header
    assert h.pruned == {
        "plane": int(plane.sum()),
        "self": int(self_.sum()),
        "singular": int(singular.sum()),
    }
    assert h.configurations + sum(h.pruned.values()) == h.swept
    stored = np.zeros(margins.shape[0], dtype=bool)
    stored[_flat(db)] = True
    np.testing.assert_array_equal(stored, ~bad.any(axis=1))


def test_rules_do_not_depend_on_theta1(ur5e, sweep, margins, rng):
    """The reason pruning the theta1 = 0 sweep is exact."""
    k = rng.choice(margins.shape[0], size=2000, replace=False)
    q = np.zeros((k.size, 6))
    q[:, 0] = rng.uniform(-np.pi, np.pi, k.size)
    q[:, 1:5] = D.grid_angles(STEP)[sweep[0][k]]
    np.testing.assert_allclose(_rule_margins(ur5e, q), margins[k], atol=1e-9)


def test_factored_determinant_matches_flange_jacobian(ur5e, rng):
    t = D.sweep_tables(ur5e, STEP)
    pt = D.prune_tables(ur5e, t)
    n = t.n
    i23, i45 = rng.integers(n * n, size=500), rng.integers(n * n, size=500)
    grid = D.grid_angles(STEP)
    q = np.zeros((500, 6))
    q[:, 1], q[:, 2], q[:, 3], q[:, 4] = grid[i23 // n], grid[i23 % n], grid[i45 // n], grid[i45 % n]
    expect = np.linalg.det(K.flange_jacobian(ur5e, q))
    got = np.einsum("ij,ij->i", pt.det23[i23], pt.det45[i45])
    np.testing.assert_allclose(got, expect, atol=1e-12)
    assert np.std(expect) > 1e-3  # not a degenerate sample


# --- Storage ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def saved(db, tmp_path_factory):
    return db.save(tmp_path_factory.mktemp("db") / "coarse.hpdb")


def _copy(src, tmp_path, name="copy.hpdb"):
    dst = tmp_path / name
    dst.write_bytes(src.read_bytes())
    return dst


def test_save_load_round_trip(ur5e, db, saved, rng):
    loaded = D.load_database(saved, ur5e, step_deg=STEP, cell=ZETA)
    assert loaded.header == db.header
    np.testing.assert_array_equal(loaded.configs, db.configs)
    np.testing.assert_array_equal(loaded.sub_start, db.sub_start)
    np.testing.assert_array_equal(loaded.tables.A, db.tables.A)
    np.testing.assert_array_equal(loaded.tables.b, db.tables.b)
    np.testing.assert_array_equal(loaded.offsets, db.offsets)
    np.testing.assert_array_equal(loaded.psi, db.psi)
    X, _ = _stored_targets(ur5e, db, rng, 50)
    for x in X:
        a, b = loaded.query(x), db.query(x)
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.error, b.error)
    assert not loaded.configs.flags.writeable
    base = loaded.configs
    while base is not None and not isinstance(base, np.memmap):
        base = base.base
    assert isinstance(base, np.memmap)  # memory-mapped, not read into memory
    info = loaded.info()
    for key in (
        "robot",
        "step_deg",
        "cell_m",
        "configurations",
        "cells",
        "bytes",
        "build_s",
        "pruned",
        "path",
    ):
        assert key in info
    assert info["bytes"] == saved.stat().st_size and info["path"] == str(saved)
    assert info["pruned"] == db.header.pruned


def test_truncated_file_is_an_error(ur5e, saved, tmp_path):
    data = saved.read_bytes()
    for cut in (len(data) - 1, len(data) // 2, 40, 10, 0):
        p = tmp_path / f"cut{cut}.hpdb"
        p.write_bytes(data[:cut])
        with pytest.raises(DatabaseError, match="truncated") as info:
            D.load_database(p, ur5e)
        assert not isinstance(info.value, DatabaseMismatch)


def test_flipped_byte_is_an_error(ur5e, saved, tmp_path, rng):
    data = bytearray(saved.read_bytes())
    data_offset = fileformat._align(
        fileformat._PREAMBLE.size + fileformat._PREAMBLE.unpack(bytes(data[: fileformat._PREAMBLE.size]))[2],
        4096,
    )
    for pos in (3, 20, 100, data_offset + 5, int(rng.integers(data_offset, len(data))), len(data) - 1):
        bad = bytearray(data)
        bad[pos] ^= 0x10
        p = tmp_path / "flipped.hpdb"
        p.write_bytes(bytes(bad))
        with pytest.raises(DatabaseError, match=r"corrupt|magic|checksum"):
            D.load_database(p, ur5e)


def test_trailing_bytes_and_foreign_files_are_errors(ur5e, saved, tmp_path):
    p = tmp_path / "long.hpdb"
    p.write_bytes(saved.read_bytes() + b"\0")
    with pytest.raises(DatabaseError, match="unexpected bytes"):
        D.load_database(p, ur5e)
    p.write_bytes(b"not a database at all, just some text" * 10)
    with pytest.raises(DatabaseError, match="not a hybrid-planner configuration database"):
        D.load_database(p, ur5e)
    with pytest.raises(DatabaseError, match="no configuration database"):
        D.load_database(tmp_path / "missing.hpdb", ur5e)


def test_wrong_robot_is_a_mismatch_showing_both_headers(ur5e, saved):
    from planner.robot import load_robot

    ur10e = load_robot("ur10e")
    with pytest.raises(DatabaseMismatch) as info:
        D.load_database(saved, ur10e)
    msg = str(info.value)
    assert ur5e.kinematics_hash in msg and ur10e.kinematics_hash in msg and "ur10e" in msg
    # Same name, other kinematics (a different tool offset) is a mismatch too.
    with pytest.raises(DatabaseMismatch, match="kinematics_hash"):
        D.load_database(saved, load_robot("ur5e", tool_offset=0.1))


def test_wrong_step_or_cell_is_a_mismatch(ur5e, saved):
    with pytest.raises(DatabaseMismatch, match=r'"step_deg": 8\.0') as info:
        D.load_database(saved, ur5e, step_deg=8.0)
    assert '"step_deg": 15.0' in str(info.value)
    with pytest.raises(DatabaseMismatch, match="cell_m"):
        D.load_database(saved, ur5e, cell=0.02)


def test_default_path_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("HYBRID_PLANNER_DATA_DIR", str(tmp_path / "data"))
    assert D.default_database_path("ur5e", 4.0, 0.01) == tmp_path / "data" / "ur5e-eta4deg-zeta10mm.hpdb"
    monkeypatch.delenv("HYBRID_PLANNER_DATA_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert D.default_database_path("ur10e", 8.0, 0.005).parent == tmp_path / "xdg" / "hybrid-planner"
    assert D.default_database_path("ur10e", 8.0, 0.005).name == "ur10e-eta8deg-zeta5mm.hpdb"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert D.data_dir() == Path.home() / ".cache" / "hybrid-planner"


def test_ensure_database_builds_caches_and_rebuilds(ur5e, monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("HYBRID_PLANNER_DATA_DIR", str(tmp_path))
    path = D.default_database_path("ur5e", STEP, ZETA)
    with caplog.at_level("WARNING", logger="planner.database"):
        first = D.ensure_database(ur5e, STEP, ZETA, progress=False)
    assert path.is_file() and first.path == path and "no configuration database" in caplog.text
    stamp = path.stat().st_mtime_ns
    caplog.clear()
    with caplog.at_level("WARNING", logger="planner.database"):
        again = D.ensure_database(ur5e, STEP, ZETA, progress=False)
    assert path.stat().st_mtime_ns == stamp and caplog.text == ""  # loaded, not rebuilt
    assert again.header == first.header
    data = bytearray(path.read_bytes())
    data[-3] ^= 1
    path.write_bytes(bytes(data))
    with caplog.at_level("WARNING", logger="planner.database"):
        rebuilt = D.ensure_database(ur5e, STEP, ZETA, progress=False)
    assert "corrupt" in caplog.text
    np.testing.assert_array_equal(rebuilt.configs, first.configs)


def test_cli_build_and_info(monkeypatch, tmp_path, capsys):
    import json

    from cli import main as cli

    out = tmp_path / "cli.hpdb"
    assert cli.main(["db", "build", "--step-deg", "15", "--out", str(out), "--quiet"]) == 0
    built = json.loads(capsys.readouterr().out)
    assert built["path"] == str(out) and built["step_deg"] == 15.0 and built["configurations"] > 0
    assert cli.main(["db", "info", "--path", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info == built
    assert cli.main(["db", "info", "--path", str(out), "--robot", "ur10e"]) == 2
    assert "does not match" in capsys.readouterr().err


# --- The default (eta = 4 deg) database ---------------------------------------------------------


@pytest.fixture(scope="module")
def default_db():
    return D.ensure_database("ur5e", progress=False)


@pytest.mark.slow
@pytest.mark.parametrize(
    "waypoint", [(0.40, 0.05, 0.25), (0.40, 0.20, 0.30), (0.40, 0.40, 0.24), (0.40, 0.40, 0.21)]
)
def test_paper_waypoints_have_a_thousand_candidates(ur5e, default_db, waypoint):
    c = default_db.query(waypoint)
    assert len(c) >= 1000
    fk = K.tool_position(ur5e, _full_q(c.q))
    assert np.all(np.linalg.norm(fk - np.asarray(waypoint), axis=1) <= D.DEFAULT_CELL_M + 1e-12)


@pytest.mark.slow
def test_default_database_loads_within_a_second(ur5e, default_db):
    import time

    t0 = time.perf_counter()
    loaded = D.load_database(default_db.path, ur5e, step_deg=4.0, cell=0.01)
    assert time.perf_counter() - t0 < 1.0
    assert loaded.header.swept == 90**4 and all(loaded.header.prune.values())


# --- The benchmark's model of the paper's layout ------------------------------------------------


def test_paper_layout_counts_match_brute_force(ur5e):
    from benchmarks.database import paper_layout

    step = 30.0  # 12^5 configurations
    layout = paper_layout(ur5e, step)
    grid = D.grid_angles(step)
    q = np.zeros((grid.size**5, 6))
    q[:, :5] = np.stack(np.meshgrid(*[grid] * 5, indexing="ij"), axis=-1).reshape(-1, 5)
    p = K.tool_position(ur5e, q)
    inside = np.all((p >= 0) & (p < 0.7), axis=1)
    assert layout["configurations"] == np.count_nonzero(inside) > 0
    ijk = np.floor(p[inside] / 0.01).astype(np.int64)
    expect = np.bincount((ijk[:, 0] * 70 + ijk[:, 1]) * 70 + ijk[:, 2], minlength=70**3)
    border = np.abs(p[inside] / 0.01 - np.round(p[inside] / 0.01)) < 1e-9
    assert np.abs(layout["counts"] - expect).sum() <= 2 * np.count_nonzero(border.any(axis=1))


@pytest.mark.slow
def test_benchmark_quick_run_reports_every_metric():
    from benchmarks.database import run

    m = run(quick=True)["metrics"]
    for key in ("build_s", "bytes", "configurations", "cells", "load_s", "query_us_median", "query_us_p99"):
        assert m[key] > 0
    assert m["candidates_per_query_mean"] > 0 and m["queries_without_candidates"] == 0
    assert m["paper_8deg"]["configurations"] > m["configurations"]
    assert m["pruned_plane"] + m["pruned_self"] + m["pruned_singular"] + m["configurations"] == m["swept"]
