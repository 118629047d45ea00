"""Trac-IK baseline (pytracik 0.0.3): the goal position with the start orientation, obstacles ignored.

As in the paper's Table I: Trac-IK gives one configuration for a tool pose, seeded with the
current (start) configuration, and knows nothing about obstacles. pytracik solves full poses
only, so the orientation is the start's (the paper keeps the orientation fixed between
states). The chain is the URDF's ``base_link`` -> ``tcp``, i.e. the same tool centre point as
:func:`planner.kinematics.tool_transform`; the constructor checks that the two agree.

Units: [m], [rad]; poses in the robot base frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from benchmarks.baselines import BaselineUnavailable, require
from planner.errors import InvalidInput, RobotModelError
from planner.kinematics import tool_transform
from planner.robot import RobotModel

SOLVE_TYPES = ("Speed", "Distance", "Manip1", "Manip2")


@dataclass(frozen=True, eq=False)
class IKResult:
    """One Trac-IK answer.

    Attributes:
        ok: Trac-IK returned a configuration.
        q: (6,) [rad] the configuration, or None.
        position_error: |F(q) - target| [m] by our forward kinematics (nan without q).
        time_ms: wall time of the ``ik`` call [ms].
        reason: why ``ok`` is False (None otherwise).
    """

    ok: bool
    q: np.ndarray | None
    position_error: float
    time_ms: float
    reason: str | None = None


class TracIK:
    """pytracik's TRAC-IK on the robot's URDF chain ``base`` -> ``tip``.

    Args:
        robot: the robot model (its ``urdf_path`` is handed to Trac-IK).
        base: base link name.
        tip: tip link name; ``"tcp"`` is the tool centre point of ``tool_transform``.
        timeout_s: Trac-IK's time limit per call [s] (5 ms is Trac-IK's and MoveIt's default).
        epsilon: Trac-IK's pose tolerance.
        solve_type: ``"Speed"`` (first solution, the default), ``"Distance"``, ``"Manip1"``
            or ``"Manip2"``.

    Raises:
        BaselineUnavailable: pytracik is not installed (the message has the install hint).
        RobotModelError: the chain does not have the robot's joints (a wrong link name gives
            0 joints, and pytracik would crash on the next call), or its tip is not our tool point.
        InvalidInput: a bad timeout, epsilon or solve type.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        base: str = "base_link",
        tip: str = "tcp",
        timeout_s: float = 0.005,
        epsilon: float = 1e-5,
        solve_type: str = "Speed",
    ) -> None:
        require("trac_ik")
        import trac_ik

        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise InvalidInput(f"timeout_s must be a finite number > 0 [s], got {timeout_s!r}")
        if not (math.isfinite(epsilon) and epsilon > 0.0):
            raise InvalidInput(f"epsilon must be a finite number > 0, got {epsilon!r}")
        if solve_type not in SOLVE_TYPES:
            raise InvalidInput(f"solve_type must be one of {', '.join(SOLVE_TYPES)}; got {solve_type!r}")
        if not robot.urdf_path.is_file():
            raise RobotModelError(f"Trac-IK needs the URDF file; {robot.urdf_path} does not exist")
        self.robot = robot
        self.timeout_s = float(timeout_s)
        try:
            self._ik = trac_ik.TracIK(
                base,
                tip,
                str(robot.urdf_path),
                timeout=float(timeout_s),
                epsilon=float(epsilon),
                solver_type=solve_type,
            )
        except Exception as exc:  # pragma: no cover - depends on the wheel
            raise BaselineUnavailable(f"pytracik could not load {robot.urdf_path}: {exc}") from exc
        if self._ik.dof != robot.n_joints:
            raise RobotModelError(
                f"Trac-IK chain {base!r} -> {tip!r} of {robot.urdf_path} has {self._ik.dof} joints, "
                f"the robot has {robot.n_joints}; check the link names"
            )
        probe = np.array([0.3, -1.2, 1.1, -1.4, -1.5, 0.4])
        pos, R = self._ik.fk(probe)
        T = tool_transform(robot, probe)[0]
        if np.abs(np.asarray(pos) - T[:3, 3]).max() > 1e-6 or np.abs(np.asarray(R) - T[:3, :3]).max() > 1e-6:
            raise RobotModelError(
                f"Trac-IK's {tip!r} is not the robot's tool point (tool offset {robot.tool_offset} m): "
                f"FK differs by {np.abs(np.asarray(pos) - T[:3, 3]).max():.2e} m"
            )

    def solve(self, q_start: object, target: object, obstacles: object = None) -> IKResult:
        """A configuration whose tool point is at ``target`` with the orientation it has at ``q_start``.

        Args:
            q_start: (6,) [rad] start configuration: the seed and the source of the orientation.
            target: (3,) [m] goal tool position, base frame.
            obstacles: ignored (Trac-IK does not consider obstacles); accepted so every
                baseline takes the same arguments.

        Raises:
            InvalidInput: a q_start or target of the wrong shape or with non-finite values.
        """
        del obstacles
        q0 = np.ascontiguousarray(q_start, dtype=np.float64)
        x = np.ascontiguousarray(target, dtype=np.float64)
        if q0.shape != (self.robot.n_joints,) or not np.all(np.isfinite(q0)):
            raise InvalidInput(
                f"q_start must be a finite ({self.robot.n_joints},) vector [rad]; got {q0.shape}"
            )
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise InvalidInput(f"target must be a finite (3,) position [m]; got {x.shape}")
        R = np.ascontiguousarray(tool_transform(self.robot, q0)[0, :3, :3], dtype=np.float64)
        t0 = time.perf_counter()
        q = self._ik.ik(x, R, seed_jnt_values=q0)
        ms = (time.perf_counter() - t0) * 1e3
        if q is None:
            return IKResult(
                False, None, math.nan, ms, f"Trac-IK found no solution within {self.timeout_s * 1e3:g} ms"
            )
        q = np.array(q, dtype=np.float64)
        q.setflags(write=False)
        err = float(np.linalg.norm(tool_transform(self.robot, q)[0, :3, 3] - x))
        return IKResult(True, q, err, ms)
