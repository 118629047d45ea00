"""The arm the control loop drives: a :class:`Driver` protocol and a simulated arm.

A real UR5e driver (RTDE, ROS) implements the same three methods; the control loop never
knows which one it has.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from planner import InvalidInput, RobotModel


class Driver(Protocol):
    def read(self) -> np.ndarray:
        """Measured joint angles (n,) [rad]."""
        ...

    def command(self, q_target: np.ndarray) -> None:
        """Move toward the joint position target (n,) [rad] (the driver limits the speed)."""
        ...

    def halt(self) -> None:
        """Stop where the arm is now."""
        ...


class SimulatedArm:
    """A perfect position-controlled arm: each joint moves toward its target at ``speed`` [rad/s]."""

    def __init__(
        self,
        robot: RobotModel,
        q0: object = None,
        *,
        speed: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        """Start at ``q0`` (n,) [rad] (default: ``robot.home_q``); ``speed`` [rad/s] default: the robot's."""
        self._robot = robot
        self._lock = threading.Lock()
        self._clock = clock
        self._q = np.array(robot.home_q if q0 is None else q0, dtype=np.float64)
        self._target = self._q.copy()
        self._speed = float(robot.max_joint_speed if speed is None else speed)
        self._t = clock()

    def _advance(self) -> None:
        now = self._clock()
        step = self._speed * max(0.0, now - self._t)
        self._t = now
        self._q += np.clip(self._target - self._q, -step, step)

    def read(self) -> np.ndarray:
        with self._lock:
            self._advance()
            return self._q.copy()

    def _checked(self, q: object, what: str, is_: str) -> np.ndarray:
        """``q`` as (n,) [rad], checked finite and within the joint limits (``what`` names it in messages).

        Raises:
            InvalidInput: wrong length, non-finite or outside the joint limits.
        """
        target = np.asarray(q, dtype=np.float64)
        r = self._robot
        if target.shape != (r.n_joints,) or not np.all(np.isfinite(target)):
            raise InvalidInput(f"{what} must be {r.n_joints} finite angles [rad]; got {target!r}")
        if np.any(target < r.lower) or np.any(target > r.upper):
            raise InvalidInput(f"{what} {target.tolist()} {is_} outside the joint limits")
        return target

    def command(self, q_target: np.ndarray) -> None:
        target = self._checked(q_target, "joint target", "is")
        with self._lock:
            self._advance()
            self._target = target.copy()

    def halt(self) -> None:
        with self._lock:
            self._advance()
            self._target = self._q.copy()

    def reset(self, q: object) -> None:
        """Put the simulated arm at ``q`` (n,) [rad] at once, holding there (simulation only).

        Raises:
            InvalidInput: wrong length, non-finite or outside the joint limits.
        """
        target = self._checked(q, "joint angles", "are")
        with self._lock:
            self._t = self._clock()
            self._q = target.copy()
            self._target = target.copy()
