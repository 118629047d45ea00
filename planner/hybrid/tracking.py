"""Waypoint following: the eq. 5 step, the bounded-speed motion of a tick and the motion checks.

Everything here is a function of the configuration it is given; the session owns the state.
"""

from __future__ import annotations

import numpy as np

from planner import collision
from planner import kinematics as K
from planner.refine import pseudo_inverse_steps

from .context import PlanningContext


def ik_step(context: PlanningContext, x: np.ndarray, q_from: np.ndarray) -> np.ndarray:
    """Eq. 5 towards the tool position ``x`` (3,) [m] from ``q_from`` (6,) [rad].

    ``theta_k = theta_{k-1} + J^+(theta_{k-1}) (x_k - F(theta_{k-1}))``, iterated
    ``options.ik_iterations`` times and clipped to the joint limits.

    Returns:
        (6,) [rad], within the joint limits.
    """
    robot = context.robot
    q = pseudo_inverse_steps(robot, q_from, x, context.options.ik_iterations, 1e-5)
    return np.clip(q, robot.lower, robot.upper)


def advance(context: PlanningContext, q: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
    """The configuration one tick of ``dt`` [s] from ``q`` towards ``target`` (both (6,) [rad]).

    Every joint moves at most ``max_joint_speed * dt`` [rad] and the tool point, to first order
    (the Jacobian at ``q``), at most ``max_tool_speed * dt`` [m]; the motion is along the
    straight joint line to ``target``, and ends exactly on it when the bounds allow.
    """
    options = context.options
    dq = target - q
    scale = 1.0
    max_abs = float(np.max(np.abs(dq)))
    if max_abs > options.max_joint_speed * dt:
        scale = options.max_joint_speed * dt / max_abs
    tool_step = float(np.linalg.norm(K.jacobian(context.robot, q)[0] @ (dq * scale)))
    if tool_step > options.max_tool_speed * dt:
        scale *= options.max_tool_speed * dt / tool_step
    return target.copy() if scale >= 1.0 else q + dq * scale


def lookahead(context: PlanningContext, q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The end (6,) [rad] of the part of the motion ``q`` -> ``target`` the arm covers within
    ``recheck_horizon_s`` at the joint-speed bound (``target`` itself when it is that near).

    When the world changes only this part is re-checked before a tick, which bounds the work
    per tick; the rest is re-checked on later ticks as the arm gets there.
    """
    dq = target - q
    reach = context.options.max_joint_speed * context.options.recheck_horizon_s
    largest = float(np.max(np.abs(dq)))
    return target if largest <= reach else q + dq * (reach / largest)


class MotionChecks:
    """Whole-body checks of configurations and straight joint motions against obstacles.

    Owns the session's FCL scratch (:class:`~planner.collision.FclChecker`). A check passes when
    the body keeps the given distance [m] (default: the safety distance d_s) from every obstacle,
    from itself and from the floor plane.
    """

    def __init__(self, context: PlanningContext) -> None:
        self.context = context
        self.checker = collision.FclChecker(context.robot)

    def free(self, q: np.ndarray, obstacles: collision.ObstacleSet, safety: float | None = None) -> bool:
        """``q`` (6,) [rad] is free: the conservative layer first, FCL only on the pairs it leaves open."""
        distance = self.context.options.safety_distance if safety is None else safety
        return collision.free_config(self.context.robot, q, obstacles, distance, self.checker)

    def motion_free(
        self, q0: np.ndarray, q1: np.ndarray, obstacles: collision.ObstacleSet, safety: float | None = None
    ) -> bool:
        """The straight joint motion ``q0`` -> ``q1`` (6,) [rad] is free throughout."""
        distance = self.context.options.safety_distance if safety is None else safety
        ok, _ = collision.motion_free(self.context.robot, q0, q1, obstacles, distance, checker=self.checker)
        return bool(ok)

    def step_free(self, q0: np.ndarray, q1: np.ndarray, obstacles: collision.ObstacleSet) -> bool:
        """``q1`` and the motion ``q0`` -> ``q1`` (6,) [rad] keep the safety distance."""
        return self.free(q1, obstacles) and self.motion_free(q0, q1, obstacles)

    def keep_distance(self, q: np.ndarray, obstacles: collision.ObstacleSet) -> tuple[float, float]:
        """(distance a motion from ``q`` (6,) [rad] must keep [m], the clearance of ``q`` [m]).

        Paper mode: the safety distance d_s (clearance: inf). Adaptive mode: d_s too, unless the
        required separation has grown under the arm so that the grown, predicted obstacles
        reach within d_s of ``q``; then a motion may not come closer than the arm already is
        (less 1 mm, the conservative layer's tolerance; OMRM's transition rule), and the
        per-tick speed limit keeps the true protective distance meanwhile.
        """
        d_s = self.context.options.safety_distance
        if not self.context.adaptive or not len(obstacles):
            return d_s, float("inf")
        status, touching, d0 = collision.clearance_state(self.context.robot, q, obstacles, d_s)
        if status == collision.FREE or d0 >= d_s or touching or d0 <= 2e-3:
            return d_s, d0
        return d0 - 1e-3, d0

    def step_ok(
        self, q0: np.ndarray, q1: np.ndarray, obstacles: collision.ObstacleSet, keep: float, d0: float
    ) -> bool:
        """The step ``q0`` -> ``q1`` (6,) [rad] keeps ``keep`` [m] (from :meth:`keep_distance`).

        When the arm is inside d_s already (``keep < d_s``), ``q1`` must also end no closer
        than the arm is now (``d0`` [m]).
        """
        d_s = self.context.options.safety_distance
        end = d_s if keep >= d_s else min(d_s, d0)
        return self.free(q1, obstacles, end) and self.motion_free(q0, q1, obstacles, keep)

    def free_run(
        self,
        q: np.ndarray,
        waypoints: np.ndarray,
        waypoint_index: int,
        obstacles: collision.ObstacleSet,
        limit: int,
    ) -> int:
        """How many of the (at most ``limit``) waypoints after ``waypoint_index`` of ``waypoints``
        (W, 3) [m] the eq. 5 chain from ``q`` (6,) [rad] (at that waypoint) tracks before a
        step or its motion would not be free."""
        tracked = 0
        for following in range(waypoint_index + 1, min(waypoint_index + 1 + limit, len(waypoints))):
            q_next = ik_step(self.context, waypoints[following], q)
            if not self.step_free(q, q_next, obstacles):
                break
            q, tracked = q_next, tracked + 1
        return tracked
