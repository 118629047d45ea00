"""Walk down OMRM's RMSE ranking and screen the candidates with the conservative layer.

Algorithm 1 checks the ranked candidates for collision one after the other; in hard queries
most of the first ranks collide with their body (the waypoint's natural configuration family
is the one in the obstacle). :class:`Screener` walks the ranking in one compiled loop per
returned candidate: the next index of the ranking (the fused RMSE/top-k pass first, then a
:class:`planner.omrm.ranking.LazyRanking` sorted a bucket at a time), the joint angles moved
near the current configuration, the capsule segments, layer (a) of :mod:`planner.collision`
with the ``HINTS`` last distinct colliding capsule-obstacle pairs tried first, the most
recent first (then ``_classify_hinted``, with the same verdicts), and the orientation cone.
It stops at the first candidate layer (a) does not prove colliding and hands it out with its
verdict and the pairs left open for FCL; the caller decides it (FCL when AMBIGUOUS) and asks
for the next one.

The order is exactly the literal ranking (RMSE, then database index), so the first
FCL-free candidate is the literal algorithm's answer (tests/test_omrm.py).

Units: [rad], [m].
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numba import njit

from planner.collision import (
    COLLIDING,
    HIT_MARGIN_M,
    TOL_M,
    ObstacleSet,
    _capsule_segment,
    _classify_hinted,
    _joint_step_cs,
    _pair_collides,
    robot_arrays,
)
from planner.omrm.ranking import LazyRanking, _decode, _nearest, _ranked_upto, _rmse_compact_top
from planner.robot import RobotModel


@njit(cache=True, inline="always")
def _hint_to_front(hint, h, k, m):  # type: ignore[no-untyped-def]
    """Pair (k, m) to the front of the hint list (2 H,), entries 0..h-1 one place back (entry h is dropped)."""
    for g in range(h, 0, -1):
        hint[2 * g], hint[2 * g + 1] = hint[2 * g - 2], hint[2 * g - 1]
    hint[0], hint[1] = k, m


@njit(cache=True)
def _screen_kernel(  # type: ignore[no-untyped-def]
    idx, words, psi, grid, phi, key, perm, bstart, state, limit, q_cur, lower, upper, origins, axes, cap_frame, cap_a, cap_b, tool_T,
    cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, use_cone, cone_axis, cone_cos,
    hint, q_out, undecided, cos_sin,
):  # fmt: skip
    """Advance ``state`` = [position in perm, sorted buckets] to the next candidate worth FCL.

    Returns (candidate index or -1 when perm[:limit] is used up, layer (a) verdict). The
    candidate's configuration is written to ``q_out`` (n,), its open pairs to
    ``undecided[0]`` (K, M). ``hint`` (2 H,): the last H distinct colliding (capsule, obstacle)
    pairs, most recent first (-1: none), tried before anything else and kept up to date.
    ``cos_sin`` (2, len(grid)): the grid angles' cosines and sines
    (joints 2..5 take grid values, moved by multiples of 2 pi, which leave both unchanged),
    so the FK computes only theta1's and the kept joints' own.
    """
    n = q_cur.shape[0]
    m = 5
    raw = np.empty(m)
    K = cap_frame.shape[0]
    F = np.zeros((n + 1, 4, 4))
    for r in range(4):
        F[0, r, r] = 1.0
    segs = np.empty((1, K, 2, 3))
    cs = np.empty((2, n))  # this candidate's joint cosines and sines
    for j in range(m, n):  # the kept joints: the same for every candidate
        cs[0, j], cs[1, j] = math.cos(q_cur[j]), math.sin(q_cur[j])
    gcos, gsin = cos_sin[0], cos_sin[1]
    H = hint.shape[0] // 2
    found = np.empty(2, dtype=np.int64)
    pos, sorted_buckets = state[0], state[1]
    end = min(limit, perm.shape[0])
    while pos < end:
        sorted_buckets = _ranked_upto(key, perm, bstart, sorted_buckets, pos)
        i = perm[pos]
        pos += 1
        _decode(idx, words, psi, grid, phi, i, raw)
        for j in range(m):
            q_out[j] = _nearest(raw[j], q_cur[j], lower[j], upper[j])
        for j in range(m, n):
            q_out[j] = q_cur[j]
        w = words[idx[i]]
        cs[0, 0], cs[1, 0] = math.cos(q_out[0]), math.sin(q_out[0])
        for j in range(1, m):
            g = (w >> (8 * (j - 1))) & 255
            cs[0, j], cs[1, j] = gcos[g], gsin[g]
        # Lazy FK: the frames up to each hinted capsule's, then that capsule-obstacle pair,
        # the most recently colliding pair first; the rest of the chain only when none of
        # them proves a collision.
        done = 0
        hit = False
        for h in range(H):
            hk, hm = hint[2 * h], hint[2 * h + 1]
            if hk < 0:
                break
            while done < cap_frame[hk]:
                _joint_step_cs(origins, axes, cs[0, done], cs[1, done], F, done)
                done += 1
            _capsule_segment(F, cap_frame, cap_a, cap_b, hk, segs)
            if _pair_collides(segs, 0, hk, hm, cap_radius, ob, safety, tol, hit_margin):
                _hint_to_front(hint, h, hk, hm)
                hit = True
                break
        if hit:
            continue
        for j in range(done, n):
            _joint_step_cs(origins, axes, cs[0, j], cs[1, j], F, j)
        for k in range(K):
            _capsule_segment(F, cap_frame, cap_a, cap_b, k, segs)
        found[0] = found[1] = -1
        status = _classify_hinted(
            segs, 0, cap_radius, plane_checked, plane_z, self_pairs, ob, safety, tol, hit_margin, undecided, found,
            False,
        )  # fmt: skip
        if status == COLLIDING:
            if (
                found[0] >= 0
            ):  # a new colliding pair (the hinted ones did not collide): in front, the oldest out
                _hint_to_front(hint, H - 1, found[0], found[1])
            continue
        if use_cone:
            zz = 0.0
            for r in range(3):
                zr = 0.0
                for c in range(3):
                    zr += F[n, r, c] * tool_T[c, 2]
                zz += zr * cone_axis[r]
            if zz < cone_cos - 1e-12:
                continue
        state[0], state[1] = pos, sorted_buckets
        return i, status
    state[0], state[1] = pos, sorted_buckets
    return -1, COLLIDING


_NO_AXIS = np.zeros(3)
HINTS = 3  # colliding pairs remembered: a person's arm across the upper arm and the forearm hits 3 capsules


class Screener:
    """One query's walk down the ranking (per-query scratch; not thread-safe).

    Args:
        robot: the robot model.
        index: (C,) the candidates' positions in the database (:attr:`Candidates.index`).
        joints: what their joints 1..5 are computed from (:attr:`Candidates.joints`: the
            database's packed grid indices and azimuths, and the target's azimuth); the
            (C, 5) angles are never built, only those of the screened candidates.
        q_cur: (n,) float64 [rad] the current configuration.
        ob: packed obstacles; safety: d_s [m] (validated by the caller).
        first: how many candidates the first pass ranks (the rest are bucketed when needed).
        cone: (unit axis (3,), cos of the half angle), or None.

    After :meth:`next` returns an index ``i >= 0``: :attr:`q` holds its configuration,
    :attr:`undecided` (K, M) its open pairs, :attr:`rank` its position in the ranking and
    :attr:`screened` how many candidates have been looked at.
    """

    def __init__(
        self,
        robot: RobotModel,
        index: np.ndarray,
        joints: Any,
        q_cur: np.ndarray,
        ob: ObstacleSet,
        safety: float,
        first: int,
        cone: tuple[np.ndarray, float] | None,
    ) -> None:
        self.robot = robot
        self._ra = robot_arrays(robot)
        self._src = (index, joints.words, joints.psi, joints.grid, float(joints.phi))
        self._cos_sin = joints.grid_cos_sin
        self.q_cur = q_cur
        self.ob = ob
        self.safety = float(safety)
        self.key, top = _rmse_compact_top(*self._src, q_cur, robot.lower, robot.upper, int(first))
        self._first = top
        self._perm = top
        ints = np.full(4 + 2 * HINTS, -1, dtype=np.int64)
        ints[:4] = (0, top.shape[0], 0, 1)
        self._bstart = ints[0:2]  # the top-k block is one sorted bucket
        self._state = ints[2:4]  # [position in perm, sorted buckets]
        self._hint = ints[4:]  # the last HINTS distinct colliding (capsule, obstacle) pairs, newest first
        self._lazy = False
        self.rank_ms = 0.0  # time spent bucketing the rest of the ranking
        self._use_cone = cone is not None
        self._cone_axis = _NO_AXIS if cone is None else np.ascontiguousarray(cone[0], dtype=np.float64)
        self._cone_cos = -2.0 if cone is None else float(cone[1])
        self.q = np.empty(robot.n_joints)
        self.undecided = np.zeros((1, robot.n_capsules, len(ob)), dtype=np.bool_)
        self.rank = -1
        self.status = COLLIDING
        self.screened = 0

    def _switch_to_lazy(self) -> bool:
        """After the top-k block: bucket the whole ranking and continue at rank k."""
        t = time.perf_counter()
        lazy = LazyRanking(self.key)
        self.rank_ms += (time.perf_counter() - t) * 1e3
        self._lazy = True
        if len(lazy) <= self._first.shape[0]:
            return False
        self._perm, self._bstart = lazy.perm, lazy.bstart
        self._state = np.array([self._first.shape[0], 0], dtype=np.int64)
        return True

    def next(self, limit: int | None = None) -> int:
        """Index of the next candidate layer (a) does not prove colliding, or -1 when none is left.

        ``limit``: screen no candidate of rank >= limit (then -1 too; see :attr:`screened`).
        """
        ra = self._ra
        robot = self.robot
        while True:
            lim = self._perm.shape[0] if limit is None else int(limit)
            i, status = _screen_kernel(
                *self._src, self.key, self._perm, self._bstart, self._state, lim, self.q_cur, robot.lower,
                robot.upper, ra.origins, ra.axes, ra.cap_frame, ra.cap_a, ra.cap_b, ra.last_T_tool, ra.radius,
                ra.plane_checked, float(robot.mounting_plane_z), ra.self_pairs, self.ob.packed, self.safety,
                TOL_M, HIT_MARGIN_M, self._use_cone, self._cone_axis, self._cone_cos, self._hint, self.q,
                self.undecided, self._cos_sin,
            )  # fmt: skip
            self.screened = int(self._state[0])  # perm positions are ranks
            if i >= 0:
                self.rank = self.screened - 1
                self.status = int(status)
                return int(i)
            if self._lazy or (limit is not None and self.screened >= limit):
                return -1
            if not self._switch_to_lazy():
                return -1
