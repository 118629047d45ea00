"""Build-time pruning of the theta1 = 0 sweep: mounting plane, self-collision, singularity.

Every rule is decided on the two factored tables of :mod:`planner.kinematics.factored` (see the
comment below for why that is exact); :func:`_pruned_by` is the compiled per-configuration
test the build kernel calls. The sixth joint is held at 0 (the UR capsules on frame 6 lie on
its axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from planner.errors import InvalidInput
from planner.geometry import point_segment, segment_segment
from planner.kinematics.factored import SweepTables
from planner.robot import RobotModel

#
# Why pruning the theta1 = 0 sweep is exact: every rule is invariant under theta1.
# * Plane (every plane-checked capsule and the tool point stay at or above the mounting plane):
#   joint 1 turns the arm about the base z axis, which changes no z coordinate.
# * Self-collision: capsules on frames >= 1 all turn rigidly with joint 1, so their mutual
#   distances do not change; capsules on frame 0 (the base) must be symmetric about the z axis
#   (checked in _check_base_capsules), so their distances to the rest do not change either.
# * Singularity: turning the whole arm rotates every Jacobian column by the same rotation R;
#   J' = blockdiag(R, R) J and det blockdiag(R, R) = 1.
#
# Factoring. With theta1 = 0, capsules on frames 0..3 (in the base frame) depend only on
# (theta2, theta3) and capsules on frames 3..6 (in frame-3 coordinates) only on (theta4, theta5).
# Pairs with both capsules on frames <= 3 are decided on the n^2 (theta2, theta3) table, pairs
# with both on frames >= 3 on the n^2 (theta4, theta5) table; only "mixed" pairs (one on a frame
# <= 2, one on a frame >= 4) need the full product, culled first by a bounding sphere of the
# wrist group (every capsule on frames >= 4) per (theta4, theta5) entry.
#
# Singularity factoring. The flange Jacobian's column i is (z_i x (p - o_i); z_i). Moving the
# reference point from the flange p to any point P multiplies J by [[I, [p - P]x], [0, I]],
# whose determinant is 1, and expressing it in frame 3 multiplies it by blockdiag(R, R).
# So |det J| = |det M| with M's columns (o_i x z_i; z_i) in frame-3 coordinates (P = frame-3
# origin). Columns 0..3 of M depend only on (theta2, theta3), columns 4..5 only on
# (theta4, theta5); the Laplace expansion along columns 4, 5 gives
# det M = sum over the 15 row pairs r < s of (-1)^(r+s+1) det M[{r,s}, {4,5}] det M[rest, {0..3}],
# a 15-term dot product of two tables.

_ROW_PAIRS = np.array([(r, s) for r in range(6) for s in range(r + 1, 6)], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class PruneTables:
    """Per-table pruning data (see the comment above). Shapes: m = n^2 table entries."""

    plane_bad23: np.ndarray  # (m,) bool: a plane-checked capsule on frames <= 3 is below the plane
    self_bad23: np.ndarray  # (m,) bool: a self pair on frames <= 3 collides
    self_bad45: np.ndarray  # (m,) bool: a self pair on frames >= 3 collides
    wrist_a: np.ndarray  # (m, W, 3) [m] wrist capsule (frames >= 4) segment starts, frame 3
    wrist_b: np.ndarray  # (m, W, 3)
    wrist_r: np.ndarray  # (W,) [m]
    wrist_plane: np.ndarray  # (W,) bool, plane-checked
    sphere: np.ndarray  # (m, 4): wrist bounding sphere centre (frame 3) and radius [m]
    low_a: np.ndarray  # (m, L, 3) [m] base-frame segments of capsules on frames <= 2 in mixed pairs
    low_b: np.ndarray  # (m, L, 3)
    low_r: np.ndarray  # (L,) [m]
    mix_start: np.ndarray  # (L + 1,) mixed pairs of low capsule l: mix_wrist[mix_start[l]:mix_start[l+1]]
    mix_wrist: np.ndarray  # (P_mixed,) index into the wrist capsules
    det23: np.ndarray  # (m, 15) signed 4x4 minors of M's columns 0..3
    det45: np.ndarray  # (m, 15) 2x2 minors of M's columns 4..5
    plane_z: float
    det_min: float


@njit(parallel=True, cache=True)
def _pairs_collide(a, b, radius, pairs):  # type: ignore[no-untyped-def]
    """(m,) bool: for table entry i, does any pair (j, k) of segments a/b (m, J, 3) overlap?"""
    m = a.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    for i in prange(m):
        for p in range(pairs.shape[0]):
            j, k = pairs[p, 0], pairs[p, 1]
            d = segment_segment(
                a[i, j, 0], a[i, j, 1], a[i, j, 2], b[i, j, 0], b[i, j, 1], b[i, j, 2],
                a[i, k, 0], a[i, k, 1], a[i, k, 2], b[i, k, 0], b[i, k, 1], b[i, k, 2],
            )  # fmt: skip
            if d < radius[j] + radius[k]:
                out[i] = True
                break
    return out


def _segments(
    T: np.ndarray, frames: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Capsule segment ends (m, J, 3) for capsules on table frames ``frames`` (J,) with local ends a, b."""
    Tf = T[:, frames]
    R, t = Tf[..., :3, :3], Tf[..., :3, 3]
    return np.einsum("mjik,jk->mji", R, a) + t, np.einsum("mjik,jk->mji", R, b) + t


def _joint_columns(T: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Columns (m, 6) (o x z; z) of a joint whose parent frame is T (m, 4, 4)."""
    J = T @ origin
    z = J[:, :3, :3] @ axis
    return np.concatenate([np.cross(J[:, :3, 3], z), z], axis=1)


def _check_base_capsules(robot: RobotModel) -> None:
    """Self-checked capsules on the base frame must lie on the z axis (theta1 invariance).

    Raises:
        InvalidInput: one does not.
    """
    frame, ca, cb = robot.capsule_frame, robot.capsule_a, robot.capsule_b
    paired = np.zeros(robot.n_capsules, dtype=bool)
    paired[robot.self_pairs.reshape(-1)] = True
    off_axis = (frame == 0) & paired
    off_axis &= (np.abs(ca[:, :2]).max(axis=1) > 1e-12) | (np.abs(cb[:, :2]).max(axis=1) > 1e-12)
    if off_axis.any():
        raise InvalidInput(
            f"robot {robot.name!r}: base-frame capsules {np.flatnonzero(off_axis).tolist()} are not on the z axis; "
            "self-collision pruning of the theta1 = 0 sweep needs them rotationally symmetric"
        )


def _positions(indices: np.ndarray) -> dict[int, int]:
    """Capsule index -> its position in ``indices``."""
    return {int(k): j for j, k in enumerate(indices)}


def _split_self_pairs(
    robot: RobotModel, pos_lo: dict[int, int], pos_hi: dict[int, int], pos_wr: dict[int, int]
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """The self pairs by table: (P23, 2) positions among the capsules on frames <= 3 (both
    there), (P45, 2) positions among those on frames >= 3 (both there), and the mixed pairs as
    (low capsule index, position among the wrist capsules), sorted."""
    frame = robot.capsule_frame
    pairs_lo, pairs_hi, mixed = [], [], []
    for j, k in robot.self_pairs.tolist():
        if max(frame[j], frame[k]) <= 3:
            pairs_lo.append((pos_lo[j], pos_lo[k]))
        elif min(frame[j], frame[k]) >= 3:
            pairs_hi.append((pos_hi[j], pos_hi[k]))
        else:
            low, wrist = (j, k) if frame[j] < frame[k] else (k, j)
            mixed.append((low, pos_wr[wrist]))
    mixed.sort()
    pl = np.array(pairs_lo, dtype=np.int64).reshape(-1, 2)
    ph = np.array(pairs_hi, dtype=np.int64).reshape(-1, 2)
    return pl, ph, mixed


def _wrist_sphere(w_a: np.ndarray, w_b: np.ndarray, w_r: np.ndarray, m: int) -> np.ndarray:
    """(m, 4) bounding sphere (centre in frame 3, radius) [m] of the wrist capsules (m, W, 3)."""
    if not w_r.size:
        return np.zeros((m, 4))
    centre = 0.5 * (w_a.mean(axis=1) + w_b.mean(axis=1))
    reach = (
        np.maximum(
            np.linalg.norm(w_a - centre[:, None], axis=2), np.linalg.norm(w_b - centre[:, None], axis=2)
        )
        + w_r
    )
    return np.concatenate([centre, reach.max(axis=1, keepdims=True)], axis=1)


def _singularity_minors(
    robot: RobotModel, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The (m, 15) signed 4x4 minors of M's columns 0..3 and 2x2 minors of its columns 4..5,
    in frame-3 coordinates (see the comment above)."""
    m = lower.shape[0]
    inv3 = np.linalg.inv(lower[:, 3])
    cols = [_joint_columns(inv3 @ lower[:, i], robot.joint_origin[i], robot.joint_axis[i]) for i in range(3)]
    cols.append(
        _joint_columns(np.broadcast_to(np.eye(4), (m, 4, 4)), robot.joint_origin[3], robot.joint_axis[3])
    )
    cols45 = [_joint_columns(upper[:, i - 3], robot.joint_origin[i], robot.joint_axis[i]) for i in (4, 5)]
    M23, M45 = np.stack(cols, axis=2), np.stack(cols45, axis=2)  # (m, 6, 4), (m, 6, 2)
    det23 = np.empty((m, len(_ROW_PAIRS)))
    det45 = np.empty((m, len(_ROW_PAIRS)))
    for p, (r, s_) in enumerate(_ROW_PAIRS):
        rest = [i for i in range(6) if i not in (r, s_)]
        det23[:, p] = (-1.0) ** (r + s_ + 1) * np.linalg.det(M23[:, rest])
        det45[:, p] = M45[:, r, 0] * M45[:, s_, 1] - M45[:, s_, 0] * M45[:, r, 1]
    return det23, det45


def prune_tables(robot: RobotModel, tables: SweepTables) -> PruneTables:
    """Everything the pruning kernel needs, from the two small tables.

    Raises:
        InvalidInput: a self-checked capsule on the base frame that is not on the z axis (its
            distances would change with theta1, so the theta1 = 0 sweep could not stand in).
    """
    if tables.lower is None or tables.upper is None:
        raise InvalidInput("prune_tables needs the frame tables of sweep_tables(), not a loaded database's")
    lower, upper = tables.lower, tables.upper
    _check_base_capsules(robot)
    frame = robot.capsule_frame
    ca, cb, cr = robot.capsule_a, robot.capsule_b, robot.capsule_radius
    lo = np.flatnonzero(frame <= 3)  # capsules on the (theta2, theta3) table
    hi = np.flatnonzero(frame >= 3)  # capsules on the (theta4, theta5) table
    wr = np.flatnonzero(frame >= 4)  # the wrist group
    lo_a, lo_b = _segments(lower, frame[lo], ca[lo], cb[lo])
    hi_a, hi_b = _segments(upper, frame[hi] - 3, ca[hi], cb[hi])
    below = (np.minimum(lo_a[..., 2], lo_b[..., 2]) - cr[lo]) < robot.mounting_plane_z
    pos_lo, pos_hi = _positions(lo), _positions(hi)
    pl, ph, mixed = _split_self_pairs(robot, pos_lo, pos_hi, _positions(wr))
    w_a, w_b = hi_a[:, [pos_hi[int(k)] for k in wr]], hi_b[:, [pos_hi[int(k)] for k in wr]]
    m = tables.A.shape[0]
    low_caps = sorted({low for low, _ in mixed})
    low_pos = [pos_lo[k] for k in low_caps]
    det23, det45 = _singularity_minors(robot, lower, upper)
    return PruneTables(
        plane_bad23=(below & robot.plane_checked[lo]).any(axis=1),
        self_bad23=_pairs_collide(lo_a, lo_b, cr[lo], pl),
        self_bad45=_pairs_collide(hi_a, hi_b, cr[hi], ph),
        wrist_a=np.ascontiguousarray(w_a),
        wrist_b=np.ascontiguousarray(w_b),
        wrist_r=np.ascontiguousarray(cr[wr]),
        wrist_plane=np.ascontiguousarray(robot.plane_checked[wr]),
        sphere=np.ascontiguousarray(_wrist_sphere(w_a, w_b, cr[wr], m)),
        low_a=np.ascontiguousarray(lo_a[:, low_pos].reshape(m, len(low_pos), 3)),
        low_b=np.ascontiguousarray(lo_b[:, low_pos].reshape(m, len(low_pos), 3)),
        low_r=np.ascontiguousarray(cr[low_caps]) if low_caps else np.zeros(0),
        mix_start=np.searchsorted([low for low, _ in mixed], [*low_caps, robot.n_capsules]).astype(np.int64),
        mix_wrist=np.array([w for _, w in mixed], dtype=np.int64),
        det23=det23,
        det45=det45,
        plane_z=float(robot.mounting_plane_z),
        det_min=float(robot.singularity_det_min),
    )


@njit(cache=True, inline="always")
def _pruned_by(A, b, i23, i45, do_plane, do_self, do_singular, pt):  # type: ignore[no-untyped-def]
    """0 = kept, else 1 + the first rule (plane, self, singular) that drops configuration (i23, i45).

    ``pt`` is the tuple of :class:`PruneTables` arrays in field order.
    """
    (plane_bad23, self_bad23, self_bad45, wa, wb, wr, wplane, sphere, la, lb, lr, mix_start, mix_wrist,
     det23, det45, plane_z, det_min) = pt  # fmt: skip
    R0, R1, R2, R3, R4, R5, R6, R7, R8 = (
        A[i23, 0], A[i23, 1], A[i23, 2], A[i23, 3], A[i23, 4], A[i23, 5], A[i23, 6], A[i23, 7], A[i23, 8],
    )  # fmt: skip
    tx, ty, tz = A[i23, 9], A[i23, 10], A[i23, 11]
    cx, cy, cz, S = sphere[i45, 0], sphere[i45, 1], sphere[i45, 2], sphere[i45, 3]
    if do_plane:
        if plane_bad23[i23]:
            return 1
        # The tool point itself (the same expression as _tool_point's z): a gripper capsule
        # that ends short of the tool point lets the point dip below the plane otherwise.
        if R6 * b[i45, 0] + R7 * b[i45, 1] + R8 * b[i45, 2] + tz < plane_z:
            return 1
        if R6 * cx + R7 * cy + R8 * cz + tz - S < plane_z:
            for w in range(wr.shape[0]):
                if wplane[w]:
                    za = R6 * wa[i45, w, 0] + R7 * wa[i45, w, 1] + R8 * wa[i45, w, 2] + tz
                    zb = R6 * wb[i45, w, 0] + R7 * wb[i45, w, 1] + R8 * wb[i45, w, 2] + tz
                    if min(za, zb) - wr[w] < plane_z:
                        return 1
    if do_self:
        if self_bad23[i23] or self_bad45[i45]:
            return 2
        bx = R0 * cx + R1 * cy + R2 * cz + tx
        by = R3 * cx + R4 * cy + R5 * cz + ty
        bz = R6 * cx + R7 * cy + R8 * cz + tz
        for low in range(lr.shape[0]):
            d = point_segment(bx, by, bz, la[i23, low, 0], la[i23, low, 1], la[i23, low, 2],
                              lb[i23, low, 0], lb[i23, low, 1], lb[i23, low, 2])  # fmt: skip
            if d - lr[low] - S > 0.0:
                continue  # the whole wrist group is clear of this capsule
            for p in range(mix_start[low], mix_start[low + 1]):
                w = mix_wrist[p]
                ax, ay, az = wa[i45, w, 0], wa[i45, w, 1], wa[i45, w, 2]
                ex, ey, ez = wb[i45, w, 0], wb[i45, w, 1], wb[i45, w, 2]
                d = segment_segment(
                    la[i23, low, 0], la[i23, low, 1], la[i23, low, 2],
                    lb[i23, low, 0], lb[i23, low, 1], lb[i23, low, 2],
                    R0 * ax + R1 * ay + R2 * az + tx, R3 * ax + R4 * ay + R5 * az + ty, R6 * ax + R7 * ay + R8 * az + tz,
                    R0 * ex + R1 * ey + R2 * ez + tx, R3 * ex + R4 * ey + R5 * ez + ty, R6 * ex + R7 * ey + R8 * ez + tz,
                )  # fmt: skip
                if d < lr[low] + wr[w]:
                    return 2
    if do_singular:
        det = 0.0
        for p in range(det23.shape[1]):
            det += det23[i23, p] * det45[i45, p]
        if abs(det) < det_min:
            return 3
    return 0
