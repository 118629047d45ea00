"""The joint grid and the factored theta1 = 0 forward kinematics every database is built from.

With theta1 = 0, ``base_T_frame3`` depends only on (theta2, theta3) and the tool point in
frame 3 only on (theta4, theta5): p = A[i23] @ b[i45] with two n^2-entry tables. They are
products of :func:`planner.kinematics.chain.joint_transforms`, the reference FK's joint
transforms; :func:`_tool_point` evaluates one entry pair inside the compiled kernels.

Frames and units: positions in the robot base frame [m], angles [rad] unless a name says
``_deg``. Grid values: theta_j = -pi + index * eta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner.errors import InvalidInput
from planner.robot import RobotModel

from . import chain as K


def grid_size(step_deg: float) -> int:
    """Number n of grid values per joint for a step ``step_deg`` [deg]; 360 / step must be an integer <= 256.

    Raises:
        InvalidInput: a step that does not divide 360 deg, or a grid too fine for uint8 indices.
    """
    if not (isinstance(step_deg, int | float) and math.isfinite(step_deg) and step_deg > 0):
        raise InvalidInput(f"step_deg must be a positive finite number of degrees; got {step_deg!r}")
    n = round(360.0 / step_deg)
    if n < 2 or abs(n * step_deg - 360.0) > 1e-9 * 360.0:
        raise InvalidInput(f"step_deg must divide 360 deg into an integer number of steps; got {step_deg}")
    if n > 256:
        raise InvalidInput(f"step_deg must be >= {360 / 256} deg (grid indices are uint8); got {step_deg}")
    return n


def grid_angles(step_deg: float) -> np.ndarray:
    """Joint grid values (n,) [rad]: -pi + k * eta, k = 0..n-1, all in [-pi, pi)."""
    n = grid_size(step_deg)
    return -np.pi + np.arange(n) * math.radians(step_deg)


def _check_symmetry(robot: RobotModel) -> None:
    """The theta1 trick needs joint 1 to turn about the base z axis through the origin."""
    R, t = robot.joint_origin[0][:3, :3], robot.joint_origin[0][:3, 3]
    axis = R @ robot.joint_axis[0]
    if not (np.allclose(axis, (0.0, 0.0, 1.0), atol=1e-12) and np.allclose(t[:2], 0.0, atol=1e-12)):
        raise InvalidInput(
            f"robot {robot.name!r}: joint 1 must rotate about the base z axis through the origin "
            f"(axis {axis.tolist()}, origin {t.tolist()}); the database relies on that symmetry"
        )


@dataclass(frozen=True, eq=False)
class SweepTables:
    """The factored theta1 = 0 kinematics on the grid. All arrays read-only.

    ``A[i23]`` (n^2, 12): ``base_T_frame3`` for (theta2, theta3) = (grid[i23 // n], grid[i23 % n])
    laid out as R row-major (9) then t (3). ``b[i45]`` (n^2, 4) [m]: the tool point in frame 3
    for (theta4, theta5) = (grid[i45 // n], grid[i45 % n]). Tool point: ``R @ b + t``.
    (``b[:, 3]`` is zero padding.) ``lower[i23, f]`` (n^2, 4, 4, 4): ``base_T_frame_f``, f = 0..3; ``upper[i45, f - 3]``
    (n^2, 4, 4, 4): ``frame3_T_frame_f``, f = 3..6 (theta6 = 0).
    """

    n: int
    step_rad: float
    A: np.ndarray
    b: np.ndarray
    lower: np.ndarray | None  # None in a loaded database (only the build needs them)
    upper: np.ndarray | None


def sweep_tables(robot: RobotModel, step_deg: float) -> SweepTables:
    """Build the (theta2, theta3) and (theta4, theta5) tables with theta1 = theta6 = 0."""
    _check_symmetry(robot)
    angles = grid_angles(step_deg)
    n = angles.size
    zero = np.zeros(1)
    shape = (n, n, 4, 4)
    f1 = K.joint_transforms(robot, 0, zero)[0]  # base_T_frame1 at theta1 = 0
    f2 = f1 @ K.joint_transforms(robot, 1, angles)  # (n, 4, 4) base_T_frame2
    f3 = f2[:, None] @ K.joint_transforms(robot, 2, angles)[None]  # (n, n, 4, 4)
    lower = np.stack(
        [
            np.broadcast_to(np.eye(4), shape),
            np.broadcast_to(f1, shape),
            np.broadcast_to(f2[:, None], shape),
            f3,
        ],
        axis=2,
    ).reshape(n * n, 4, 4, 4)
    j4 = K.joint_transforms(robot, 3, angles)  # frame3_T_frame4
    w5 = j4[:, None] @ K.joint_transforms(robot, 4, angles)[None]  # (n, n, 4, 4) frame3_T_frame5
    w6 = w5 @ K.joint_transforms(robot, 5, zero)[0]  # frame3_T_frame6, theta6 = 0
    upper = np.stack(
        [np.broadcast_to(np.eye(4), shape), np.broadcast_to(j4[:, None], shape), w5, w6], axis=2
    ).reshape(n * n, 4, 4, 4)
    frame3 = lower[:, 3]
    A = np.ascontiguousarray(np.concatenate([frame3[:, :3, :3].reshape(-1, 9), frame3[:, :3, 3]], axis=1))
    b = np.zeros((n * n, 4))  # padded to 32-byte rows: one aligned load per gather
    b[:, :3] = (upper[:, 3] @ robot.last_T_tool)[:, :3, 3]
    for arr in (A, b, lower, upper):
        arr.setflags(write=False)
    return SweepTables(n=n, step_rad=math.radians(step_deg), A=A, b=b, lower=lower, upper=upper)


@njit(cache=True, inline="always")
def _tool_point(A, b, i23, i45):  # type: ignore[no-untyped-def]
    """Tool point (x, y, z) [m] at theta1 = 0 of the table entries ``A[i23]`` (12,) and ``b[i45]`` (4,)."""
    bx, by, bz = b[i45, 0], b[i45, 1], b[i45, 2]
    px = A[i23, 0] * bx + A[i23, 1] * by + A[i23, 2] * bz + A[i23, 9]
    py = A[i23, 3] * bx + A[i23, 4] * by + A[i23, 5] * bz + A[i23, 10]
    pz = A[i23, 6] * bx + A[i23, 7] * by + A[i23, 8] * bz + A[i23, 11]
    return px, py, pz
