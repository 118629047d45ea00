"""Query results and the compiled query kernels.

A query visits the sub-cells within zeta of the target's (rho, z) and decides every stored
configuration there on its stored (rho_c, z_c); the survivors' joint angles
(:attr:`Candidates.q`, computed on first access) turn them by
theta1 = atan2(y, x) - psi_c with psi_c = atan2(py_c, px_c) stored in float64, so theta1 is
exact (to float64 rounding), not a grid value.

Stored positions. Each configuration's (rho_c, z_c) is kept as two int32 offsets from the
centre of its zeta cell in units of ``quantum`` = zeta / 2^32 (2.3e-12 m at zeta = 1 cm);
the build records the largest difference ``position_error_m`` between those and the float64
values (about quantum / 2), and ``margin`` (twice that, plus float rounding) bounds the
difference between the error d~ computed from them and the float64 error d.

Deciding. Sub-cells whose every corner is within zeta - SEARCH_SLACK_M of the target are
*inside*: all their configurations are kept, with no test (vectorised loops over contiguous
memory). In the border sub-cells, d~ <= zeta - margin keeps, d~ > zeta + margin drops, and the
rare configuration in between is decided exactly, from the factored tables
(:func:`planner.kinematics.factored._tool_point`), the way the build computed it. So the returned
set is exactly {stored theta : d(theta) <= zeta} with d computed in float64 from the tables, and
the reported errors are d~ (within ``margin`` of d; exact for those decided from the tables).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from planner.kinematics.factored import _tool_point

# Slack [m] added to the cell search of a query so that a configuration binned by the build
# kernel is never missed because the query computed its (rho, z) a rounding error apart.
# It only widens the search; the error test decides.
SEARCH_SLACK_M = 1e-9
# Float rounding [m] of the query's error arithmetic (positions <= a few metres, float64),
# added to the margin on top of twice the stored position error; generous by design.
ROUNDING_SLACK_M = 1e-14


class _Joints(NamedTuple):
    """What :attr:`Candidates.q` is computed from: the database's arrays and the target azimuth."""

    words: np.ndarray  # (N,) uint32, the four grid indices of each configuration
    psi: np.ndarray  # (N,) [rad]
    grid: np.ndarray  # (n,) [rad]
    phi: float  # [rad] atan2(y, x) of the target
    grid_cos_sin: np.ndarray  # (2, n): cos and sin of ``grid``


@dataclass(frozen=True, eq=False)
class Candidates:
    """The stored configurations that reach one tool position.

    A query finds ``index`` and ``error``; ``q`` is computed from them on first access (and
    kept): for many candidates, writing C x 5 angles is comparable to the query itself, so a
    caller that needs only some candidates, or works from the grid indices
    (``db.configs[index]``) and ``theta1 = atan2(y, x) - db.psi[index]``, skips it; a caller
    that reads ``q`` at once pays what an eager query would have (the query prefetches the
    data ``q`` needs).

    Attributes:
        index: (C,) int64 positions of the candidates in :attr:`ConfigurationDatabase.configs`.
        error: (C,) [m] distance of each configuration's tool point from the target, all <= zeta
            (to within :attr:`ConfigurationDatabase.error_bound`, a few 1e-12 m, of the float64
            distance; the membership test itself is exact).
        reason: why C == 0 (``None`` otherwise).
        q: (C, 5) [rad] joints 1..5 (read-only); theta1 exact (to float64 rounding) in
            [-pi, pi), theta2..theta5 grid values in [-pi, pi). The sixth joint is free (the
            database holds it at 0).
        joints: what ``q`` is computed from (the database's arrays and the target azimuth);
            ``None`` when C == 0.
    """

    index: np.ndarray
    error: np.ndarray
    reason: str | None = None
    joints: _Joints | None = field(default=None, repr=False)

    @functools.cached_property
    def q(self) -> np.ndarray:
        """(C, 5) [rad] joints 1..5, computed on first access (see the class docstring)."""
        if self.joints is None:
            q = np.empty((0, 5))
        else:
            j = self.joints
            q = _joints_kernel(self.index, j.words, j.psi, j.grid, j.phi)
        q.setflags(write=False)
        return q

    def __len__(self) -> int:
        return int(self.index.shape[0])


def _empty(reason: str) -> Candidates:
    err = np.empty(0)
    idx = np.empty(0, dtype=np.int64)
    for a in (err, idx):
        a.setflags(write=False)
    return Candidates(index=idx, error=err, reason=reason)


def _prefetch_intrinsic(typingctx, arr, i):  # type: ignore[no-untyped-def]
    """Ask the CPU to fetch the cache line of ``arr[i]`` (1D array), without waiting for it.

    A query reads many short runs scattered over a large file; it asks for them all at once,
    before the loops that use them (llvm.prefetch: read, keep in all cache levels).
    """
    if not isinstance(arr, types.Array) or arr.ndim != 1 or not isinstance(i, types.Integer):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]], wraparound=False)
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]), "llvm.prefetch.p0i8"
        )
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(arr, i), codegen


_prefetch: Any = intrinsic(_prefetch_intrinsic)  # called as _prefetch(arr, i) in compiled code


@njit(cache=True, error_model="numpy")
def _segments(sub_start, fine, S, z0, n_rho, n_z, rho, z, reach, inner):  # type: ignore[no-untyped-def]
    """Runs of ``configs`` to visit for target (rho, z): (start, end, zeta cell, inside) per run, R, N_in, N_bd.

    A sub-cell (side ``fine``) is visited when its rectangle comes within ``reach`` of the
    target, and is *inside* when its farthest corner is within ``inner``. Per column of
    sub-cells both are intervals of rows, found from the disk's chord (no per-sub-cell test);
    each interval is cut where it crosses into another zeta cell (another origin of the
    position offsets, elsewhere in memory), so every run is contiguous in ``configs``.
    N_in and N_bd count the configurations in inside and in the other (border) runs.
    """
    fr0 = max(math.floor((rho - reach) / fine), 0)
    fr1 = min(math.floor((rho + reach) / fine), n_rho * S - 1)
    cap = max(fr1 - fr0 + 1, 0) * 12  # <= 3 bands of <= 2 S + 3 rows each: <= 9 runs a column
    start = np.empty(cap, dtype=np.int64)
    end = np.empty(cap, dtype=np.int64)
    cell_of = np.empty(cap, dtype=np.int64)
    inside = np.empty(cap, dtype=np.bool_)
    m = 0
    n_in = 0
    n_bd = 0
    SS = S * S
    fz_max = n_z * S - 1
    inner2 = inner * inner
    for fr in range(fr0, fr1 + 1):
        a0 = fr * fine - rho
        a1 = (fr + 1) * fine - rho
        dr = max(a0, -a1, 0.0)
        h2 = reach * reach - dr * dr
        if h2 < 0.0:
            continue
        h = math.sqrt(h2)
        lo = max(math.floor((z - h - z0) / fine), 0)
        hi = min(math.floor((z + h - z0) / fine), fz_max)
        far2 = max(-a0, a1) ** 2  # farthest rho of the column from the target, squared
        ilo, ihi = hi + 1, hi  # the inside rows (none yet)
        if inner2 > far2:
            g = math.sqrt(inner2 - far2)
            ilo = max(math.ceil((z - g - z0) / fine), lo)
            ihi = min(math.floor((z + g - z0) / fine) - 1, hi)
            # The decision is the corner test itself (the chord only guesses where it flips).
            while ilo <= ihi and (z - (z0 + ilo * fine)) ** 2 + far2 > inner2:
                ilo += 1
            while ihi >= ilo and (z0 + (ihi + 1) * fine - z) ** 2 + far2 > inner2:
                ihi -= 1
            if ilo > ihi:
                ilo, ihi = hi + 1, hi
        c_rho = fr // S
        s_rho = fr - c_rho * S
        for band in range(3):  # border rows below, inside rows, border rows above
            if band == 0:
                b0, b1 = lo, min(ilo - 1, hi)
            elif band == 1:
                b0, b1 = ilo, ihi
            else:
                b0, b1 = max(ihi + 1, ilo), hi
            fz = b0
            while fz <= b1:
                cz = fz // S
                last = min(b1, cz * S + S - 1)
                cell = c_rho * n_z + cz
                key0 = cell * SS + s_rho * S - cz * S  # key of row fz is key0 + fz
                s, e = sub_start[key0 + fz], sub_start[key0 + last + 1]
                if e > s:
                    start[m] = s
                    end[m] = e
                    cell_of[m] = cell
                    inside[m] = band == 1
                    m += 1
                    if band == 1:
                        n_in += e - s
                    else:
                        n_bd += e - s
                fz = last + 1
    return start, end, cell_of, inside, m, n_in, n_bd


@njit(cache=True, error_model="numpy")  # no zero-division checks, so the loops vectorise
def _query_kernel(  # type: ignore[no-untyped-def]
    words, offsets, psi, sub_start, A, b, n, fine, S, z0, n_rho, n_z, zeta, quantum, x, y, z, tol, slack,
    margin,
):  # fmt: skip
    """Candidates (error (C,) [m], positions in ``configs`` (C,)) within ``tol`` of (x, y, z).

    ``offsets`` (2, N) int32 are the configurations' rho and z offsets from their zeta cell's
    centre in units of ``quantum``; ``words`` (N,) uint32 their four uint8 grid indices
    (little-endian, i2 in the low byte), used with the tables ``A``, ``b`` for those too close
    to tol to decide from the offsets. Configurations in inside sub-cells (every corner within
    tol - slack) are all kept; those in border sub-cells are compacted by their stored error.
    Output order: the inside runs, then the kept border configurations, each in storage order.

    The joint angles are :func:`_joints_kernel`'s job, when asked for; ``psi`` (N,) [rad] and
    ``words`` are only prefetched here for it (a query mostly waits on memory).
    """
    rho = math.sqrt(x * x + y * y)
    start, end, cell_of, inside, m, n_in, n_bd = _segments(
        sub_start, fine, S, z0, n_rho, n_z, rho, z, tol + slack, tol - slack
    )
    off_r, off_z = offsets[0], offsets[1]
    for j in range(m):  # start fetching every run, 64-byte lines (16 offsets)
        s0, e0 = start[j], end[j]
        for k in range(s0, e0, 16):
            _prefetch(off_r, k)
            _prefetch(off_z, k)
        _prefetch(off_r, e0 - 1)
        _prefetch(off_z, e0 - 1)
    for j in range(m):  # and what the joint angles need, so that Candidates.q finds it in cache
        s0, e0 = start[j], end[j]
        for k in range(s0, e0, 16):
            _prefetch(words, k)
        _prefetch(words, e0 - 1)
        for k in range(s0, e0, 8):
            _prefetch(psi, k)
        _prefetch(psi, e0 - 1)
    err = np.empty(n_in + n_bd)
    idx = np.empty(n_in + n_bd, dtype=np.int64)
    border_idx = np.empty(n_bd, dtype=np.int64)
    border_d2 = np.empty(n_bd)
    lo2 = (tol - margin) * (tol - margin)
    hi2 = (tol + margin) * (tol + margin)
    o = 0
    nb = 0
    unsure = 0
    for j in range(m):
        cell = cell_of[j]
        base_r = (cell // n_z + 0.5) * zeta - rho
        base_z = z0 + (cell % n_z + 0.5) * zeta - z
        s0, cnt = start[j], end[j] - start[j]
        if inside[j]:  # slices, so that the loop vectorises
            ur, uz, e, d = off_r[s0 : s0 + cnt], off_z[s0 : s0 + cnt], err[o : o + cnt], idx[o : o + cnt]
            for i in range(cnt):
                er = base_r + ur[i] * quantum
                ez = base_z + uz[i] * quantum
                e[i] = math.sqrt(er * er + ez * ez)
                d[i] = s0 + i
            o += cnt
        else:
            for k in range(s0, s0 + cnt):
                er = base_r + off_r[k] * quantum
                ez = base_z + off_z[k] * quantum
                d2 = er * er + ez * ez
                border_d2[nb] = d2
                border_idx[nb] = k
                nb += d2 <= hi2  # branch-free compaction
                unsure += (d2 <= hi2) & (d2 > lo2)
    if unsure:  # within the margin of tol: decide exactly, from the tables
        tol2 = tol * tol
        keep = 0
        for p in range(nb):
            d2 = border_d2[p]
            k = border_idx[p]
            if d2 > lo2:
                w = words[k]
                i23 = (w & 255) * n + ((w >> 8) & 255)
                i45 = ((w >> 16) & 255) * n + (w >> 24)
                px, py, pz = _tool_point(A, b, i23, i45)
                er = math.sqrt(px * px + py * py) - rho
                ez = pz - z
                d2 = er * er + ez * ez
                if d2 > tol2:
                    continue
            border_d2[keep] = d2
            border_idx[keep] = k
            keep += 1
        nb = keep
    for p in range(nb):
        err[o + p] = math.sqrt(border_d2[p])
        idx[o + p] = border_idx[p]
    count = o + nb
    return err[:count], idx[:count]


@njit(cache=True, error_model="numpy")
def _joints_kernel(idx, words, psi, grid, phi):  # type: ignore[no-untyped-def]
    """q (C, 5) [rad] of configurations ``idx`` (C,) for a target at azimuth ``phi`` [rad].

    theta1 = phi - psi wrapped to [-pi, pi); theta2..theta5 = ``grid`` at the four indices in
    ``words``. Runs of consecutive ``idx`` (most of them) read memory sequentially.
    """
    count = idx.size
    q = np.empty((count, 5))
    pi = math.pi
    two_pi = 2.0 * pi
    for i in range(count):
        k = idx[i]
        t = phi - psi[k]  # in (-2 pi, 2 pi)
        t += two_pi if t < -pi else 0.0
        t -= two_pi if t >= pi else 0.0
        w = words[k]
        q[i, 0] = t
        q[i, 1] = grid[w & 255]
        q[i, 2] = grid[(w >> 8) & 255]
        q[i, 3] = grid[(w >> 16) & 255]
        q[i, 4] = grid[w >> 24]
    return q
