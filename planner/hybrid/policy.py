"""What the session does at a waypoint: the eq. 5 step, or OMRM, the fallback or a hold.

:class:`Policy` chooses the joint targets for the current waypoint. In paper mode it takes the
eq. 5 step when it and its motion keep the safety distance, else OMRM's reconfiguration, else
the sampling-based fallback, else it holds. The adaptive mode adds hysteresis: once
reconfigured the arm stays in its configuration family while that is safe and returns to the
nominal family only when that is clear by the whole hysteresis band; a reconfiguration may
aim at a waypoint ahead (:mod:`planner.hybrid.ahead`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from planner import collision, fallback, omrm

from . import ahead
from .context import PlanningContext
from .tracking import MotionChecks, ik_step


@dataclass(frozen=True)
class Decision:
    """The joint targets for a waypoint, and the event that says why.

    Attributes:
        targets: joint targets, each (6,) [rad], reached in order by straight joint motions;
            empty when the arm must hold.
        waypoint_index: the waypoint the last target reaches (ahead of the current one when a
            reconfiguration aims at a waypoint ahead).
        kind: the event to emit (``return``, ``reconfigure``, ``fallback``, ``hold``), or None
            for a plain eq. 5 step.
        detail: the event's text (for ``hold``: the hold reason).
        time_ms: the event's planning time [ms].
        data: the event's data.
        omrm_ms: OMRM's time [ms] when it ran, else None.
    """

    targets: tuple[np.ndarray, ...]
    waypoint_index: int
    kind: str | None = None
    detail: str = ""
    time_ms: float = 0.0
    data: dict = field(default_factory=dict)
    omrm_ms: float | None = None


def _transition(result: omrm.OMRMResult) -> np.ndarray | None:
    """OMRM's transition (L, 6) [rad]: its via configuration (when it has one), then its answer."""
    if not result.ok or result.q is None:
        return None
    return np.array([result.q] if result.via is None else [result.via, result.q], dtype=float)


class Policy:
    """The choice of joint targets per waypoint, with the adaptive mode's hysteresis state.

    Invariant: ``q_nominal`` (6,) [rad] is the eq. 5 chain from the start along every waypoint
    decided so far, reconfigured or not; ``reconfigured`` says the arm is in another
    configuration family than that chain, ``returning`` that it is on its way back to it.
    """

    def __init__(self, context: PlanningContext, checks: MotionChecks, q_start: np.ndarray) -> None:
        self.context = context
        self.checks = checks
        self.q_nominal = q_start.copy()
        self.reconfigured = False
        self.returning = False
        self.reconfigurations_avoided = 0  # single-threshold triggers the hysteresis band absorbed
        self.returns_deferred = 0  # waypoints where the nominal solution was free but inside the band

    def decide(
        self,
        q: np.ndarray,
        tool: np.ndarray,
        waypoints: np.ndarray,
        waypoint_index: int,
        obstacles: collision.ObstacleSet,
    ) -> Decision:
        """The joint targets from ``q`` (6,) [rad] (tool at ``tool`` (3,) [m]) for waypoint
        ``waypoint_index`` of ``waypoints`` (W, 3) [m] in the checked world ``obstacles``."""
        x = waypoints[waypoint_index]
        if self.context.adaptive:
            step = self._adaptive_step(q, x, waypoint_index, obstacles)
            if step is not None:
                return step
        else:
            q_ik = ik_step(self.context, x, q)
            if self.checks.step_free(q, q_ik, obstacles):
                return Decision((q_ik,), waypoint_index)
        return self._reconfigure(q, tool, waypoints, waypoint_index, obstacles)

    def recheck(self, q: np.ndarray, look: np.ndarray, obstacles: collision.ObstacleSet) -> bool:
        """The motion ``q`` -> ``look`` (6,) [rad] of a committed target is still free in a changed world."""
        keep, _ = self.checks.keep_distance(q, obstacles)
        free = self.checks.motion_free(q, look, obstacles, keep)
        if (
            free
            and keep < self.context.options.safety_distance
            and not self.checks.motion_free(q, look, obstacles)
        ):
            self.reconfigurations_avoided += 1  # a single-threshold re-check would reconfigure
        return free

    # --- adaptive mode ----------------------------------------------------------------------
    def _adaptive_step(
        self, q: np.ndarray, x: np.ndarray, waypoint_index: int, obstacles: collision.ObstacleSet
    ) -> Decision | None:
        """The return to the nominal family or the eq. 5 step; None when OMRM must decide."""
        d_s = self.context.options.safety_distance
        q_nominal = ik_step(self.context, x, self.q_nominal)
        self.q_nominal = q_nominal
        keep, d0 = self.checks.keep_distance(q, obstacles)
        if self.reconfigured:
            back = self._return(q, x, q_nominal, waypoint_index, obstacles, keep, d0)
            if back is not None:
                return back
        q_ik = ik_step(self.context, x, q)
        if not self.checks.step_ok(q, q_ik, obstacles, keep, d0):
            return None
        if keep < d_s and not self.checks.step_free(q, q_ik, obstacles):
            self.reconfigurations_avoided += 1  # a single-threshold trigger would fire here
        if not self.reconfigured:
            self.q_nominal = q_ik  # the arm is on the nominal chain
        return Decision((q_ik,), waypoint_index)

    def _return(
        self,
        q: np.ndarray,
        x: np.ndarray,
        q_nominal: np.ndarray,
        waypoint_index: int,
        obstacles: collision.ObstacleSet,
        keep: float,
        d0: float,
    ) -> Decision | None:
        """Head back towards ``q_nominal`` (6,) [rad] when it is clear by the whole band.

        At most ``return_step_rad`` of extra joint motion per waypoint, so the return rides
        along the path; every blend reaches ``x`` (3,) [m] and is checked like any step.
        None when the arm stays in its family.
        """
        options = self.context.options
        band = options.adaptive.hysteresis_m
        if self.checks.free(q_nominal, obstacles, options.safety_distance + band):
            q_ik = ik_step(self.context, x, q)
            gap = q_nominal - q_ik
            largest = float(np.max(np.abs(gap)))
            step = options.adaptive.return_step_rad
            q_back = q_nominal if largest <= step else ik_step(self.context, x, q_ik + gap * (step / largest))
            if self.checks.step_ok(q, q_back, obstacles, keep, d0):
                first = not self.returning
                self.returning = largest > step
                self.reconfigured = self.returning
                if not first:
                    return Decision((q_back,), waypoint_index)
                return Decision(
                    (q_back,),
                    waypoint_index,
                    "return",
                    f"nominal configuration clear by {band * 100:.0f} cm more than required"
                    f" at waypoint {waypoint_index}",
                    data={"q_old": q.tolist(), "q_nominal": q_nominal.tolist()},
                )
        elif self.checks.free(q_nominal, obstacles):
            self.returns_deferred += 1  # free, but inside the band: stay (no chatter)
        self.returning = False
        return None

    # --- when the eq. 5 step collides -------------------------------------------------------
    def _reconfigure(
        self,
        q: np.ndarray,
        tool: np.ndarray,
        waypoints: np.ndarray,
        waypoint_index: int,
        obstacles: collision.ObstacleSet,
    ) -> Decision:
        """OMRM's reconfiguration (aimed ahead in the adaptive mode), else the fallback, else a hold."""
        options = self.context.options
        t0 = time.perf_counter()
        result = self._omrm_pick(q, waypoints[waypoint_index], obstacles)
        reached = waypoint_index
        if self.context.adaptive and options.adaptive.ahead_queries and result.ok and result.q is not None:
            reached, result = self._reach_ahead(q, tool, waypoints, waypoint_index, result, obstacles)
        omrm_ms = (time.perf_counter() - t0) * 1e3
        if result.ok and result.q is not None:
            for skipped in range(waypoint_index + 1, reached + 1):
                self.q_nominal = ik_step(self.context, waypoints[skipped], self.q_nominal)
            # OMRM checked its transition through ``via`` when it gives one (the straight
            # motion to result.q may collide): follow that path, not the straight line.
            via = None if result.via is None else np.asarray(result.via, dtype=float)
            self.reconfigured, self.returning = True, False
            ahead_text = (
                f" for waypoint {reached}, {reached - waypoint_index} ahead"
                if reached > waypoint_index
                else ""
            )
            return Decision(
                (result.q,) if via is None else (via, result.q),
                reached,
                "reconfigure",
                f"body would collide at waypoint {waypoint_index}; OMRM picked candidate"
                f" {result.checked} of {result.candidates}" + ahead_text,
                time_ms=omrm_ms,
                data={
                    "q_old": q.tolist(),
                    "q_new": result.q.tolist(),
                    "joint_change": result.joint_change_mean_abs,
                    "via": None if result.via is None else np.asarray(result.via).tolist(),
                    "waypoints_ahead": reached - waypoint_index,
                    "corridor": np.vstack([tool[None, :], waypoints[waypoint_index : reached + 1]]).tolist(),
                },
                omrm_ms=omrm_ms,
            )
        return self._fallback(q, waypoints[waypoint_index], waypoint_index, obstacles, result, omrm_ms)

    def _fallback(
        self,
        q: np.ndarray,
        x: np.ndarray,
        waypoint_index: int,
        obstacles: collision.ObstacleSet,
        result: omrm.OMRMResult,
        omrm_ms: float,
    ) -> Decision:
        """The sampling-based fallback's path from ``q`` (6,) [rad] to ``x`` (3,) [m] after OMRM's
        ``result`` failed; a hold when it finds none."""
        options = self.context.options
        t0 = time.perf_counter()
        found = fallback.plan_to_target(
            self.context.database,
            q,
            x,
            obstacles,
            safety=options.safety_distance,
            time_limit_s=options.fallback_time_s,
            checker=self.checks.checker,
        )
        ms = (time.perf_counter() - t0) * 1e3
        if found.ok and found.path is not None and len(found.path) > 1:
            self.reconfigured, self.returning = True, False
            return Decision(
                tuple(np.asarray(p, dtype=float) for p in found.path[1:]),
                waypoint_index,
                "fallback",
                f"OMRM: {result.reason}; RRT-Connect path of {len(found.path)} states",
                time_ms=ms,
                omrm_ms=omrm_ms,
            )
        reason = f"no safe configuration for waypoint {waypoint_index}: OMRM: {result.reason}; fallback: {found.reason}"
        return Decision((), waypoint_index, "hold", reason, omrm_ms=omrm_ms)

    def _omrm_pick(self, q: np.ndarray, x: np.ndarray, obstacles: collision.ObstacleSet) -> omrm.OMRMResult:
        """OMRM for the tool position ``x`` (3,) [m] from ``q`` (6,) [rad].

        With the adaptive mode's hysteresis the pick first asks for the band's extra clearance,
        so the new family stays safe; it falls back to the plain safety distance.
        """
        options = self.context.options
        database, checker = self.context.database, self.checks.checker
        if self.context.adaptive and options.adaptive.hysteresis_m > 0:
            wide = replace(
                options.omrm, safety_distance=options.omrm.safety_distance + options.adaptive.hysteresis_m
            )
            result = omrm.reconfigure(database, q, x, obstacles, wide, checker=checker)
            if result.ok:
                return result
        return omrm.reconfigure(database, q, x, obstacles, options.omrm, checker=checker)

    def _reach_ahead(
        self,
        q: np.ndarray,
        tool: np.ndarray,
        waypoints: np.ndarray,
        waypoint_index: int,
        result: omrm.OMRMResult,
        obstacles: collision.ObstacleSet,
    ) -> tuple[int, omrm.OMRMResult]:
        """(waypoint reached, OMRM's pick for it) to use instead of ``result`` (the pick for
        ``waypoint_index``): a pick for a waypoint ahead, reached while the tool advances along
        the path, when it keeps the tool in the A* corridor and is expected to reach the goal
        sooner (:func:`planner.hybrid.ahead.choose`)."""
        options = self.context.options
        picks = {waypoint_index: result}

        def pick(index: int) -> np.ndarray | None:
            picks[index] = self._omrm_pick(q, waypoints[index], obstacles)
            return _transition(picks[index])

        first = _transition(result)
        assert first is not None
        reached = ahead.choose(
            self.context.robot, q, tool, waypoints, waypoint_index, first,
            pick=pick,
            free_run=lambda q_j, j, limit: self.checks.free_run(q_j, waypoints, j, obstacles, limit),
            max_joint_speed=options.max_joint_speed,
            max_tool_speed=options.max_tool_speed,
            corridor_m=options.ee_clearance,
            queries=options.adaptive.ahead_queries,
            horizon=options.replan_every,
        )  # fmt: skip
        return reached, picks[reached]
