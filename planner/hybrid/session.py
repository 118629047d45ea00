"""One step-by-step run of the hybrid planner (:class:`Session`; see :mod:`planner.hybrid`)."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from planner import astar, collision, fallback, omrm
from planner import kinematics as K
from planner.errors import InvalidInput, NoPath, OutsideGrid
from planner.hybrid import ahead
from planner.obstacles import Obstacle
from planner.refine import pseudo_inverse_steps
from planner.safety import adaptive

from .options import HybridOptions
from .results import Event, StepResult

if TYPE_CHECKING:
    from .planner import HybridPlanner


def _world_key(obstacles: Sequence[Obstacle]) -> tuple:
    """A value that changes whenever any obstacle's shape or pose changes."""
    return tuple(
        (o.id, o.kind, o.position.tobytes(), o.orientation.tobytes(), o.size.tobytes(), o.radius, o.length)
        for o in obstacles
    )


class Session:
    """The mutable state of one run: where the arm is, its path, its joint target, its events.

    With ``keep_history`` (the batch :meth:`HybridPlanner.plan`) the session keeps every event,
    A* and OMRM time and tracking error of the run. Without it (an online task, which may hold
    for hours) a step's events are only in its :class:`StepResult`, the planning times only
    until :meth:`take_timings` hands them out, and the last ``HISTORY`` tracking errors.
    """

    HISTORY = 4096

    def __init__(
        self,
        planner: HybridPlanner,
        q_start: np.ndarray,
        goal: np.ndarray,
        options: HybridOptions,
        *,
        keep_history: bool = True,
    ) -> None:
        self.p = planner
        self.o = options
        self.robot = planner.robot
        self.q = K.as_configurations(q_start, 6, "q_start")[0].copy()
        g = np.asarray(goal, dtype=float).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise InvalidInput(f"goal must be 3 finite numbers [m], got {np.asarray(goal).tolist()}")
        self.goal = g
        self.checker = collision.FclChecker(self.robot)
        self.state = "running"
        self.keep_history = keep_history
        self._taken = (0, 0)  # astar_ms / omrm_ms entries take_timings has handed out
        self.events: list[Event] = []
        self.astar_ms: list[float] = []
        self.omrm_ms: list[float] = []
        self.tracking_error: list[float] | deque[float] = [] if keep_history else deque(maxlen=self.HISTORY)
        self.waypoints: np.ndarray | None = None  # (W, 3) current A* path
        self.k = 0  # index of the current target waypoint in self.waypoints
        self.targets: list[
            np.ndarray
        ] = []  # joint-space targets still to reach (fallback paths have several)
        self.steps = 0  # planning steps taken (waypoints reached)
        self.steps_since_replan = 0
        self.occupied: np.ndarray | None = None
        self.t = 0.0
        self.hold_reason: str | None = None
        self._was_holding = False  # the arm held at the end of the previous tick
        self.verified_key: tuple | None = None  # the world the current joint targets were checked in
        self.adaptive = options.mode == "adaptive"
        self.separation = (
            adaptive.separation_params(self.robot, options.adaptive, options.safety_distance)
            if self.adaptive
            else None
        )
        self.slowed_ticks = 0
        self.speed_scale = 1.0
        # Hysteresis (adaptive mode): the nominal tracking solution (eq. 5 steps from the start,
        # never reconfigured) and whether the arm is in another configuration family now.
        self.q_nominal = self.q.copy()
        self.reconfigured = False
        self.returning = False  # on the way back to the nominal family
        self.reconfigurations_avoided = 0
        self.returns_deferred = 0
        self._held: dict[str, list[tuple[float, float]]] = {}  # id -> [(t, S_static)] of the last hold_s

    # --- bookkeeping -----------------------------------------------------------------------
    def _emit(self, kind: str, t: float, detail: str = "", time_ms: float = 0.0, **data: object) -> Event:
        e = Event(kind=kind, t=t, step=self.steps, detail=detail, time_ms=time_ms, data=dict(data))
        self.events.append(e)
        return e

    def tool(self) -> np.ndarray:
        return K.tool_position(self.robot, self.q)[0]

    # --- the pieces of one planning step ---------------------------------------------------
    def _replan(self, t: float, why: str) -> bool:
        """A* from the current tool position to the goal. False (and hold) when there is no path.

        When the tool point itself lies in an inflated cell (a person came close to the
        gripper while the body is clear), A* starts from the nearest free cell and the path
        begins with the short move there; that move is checked like every other.
        """
        assert self.occupied is not None
        t0 = time.perf_counter()
        start = self.tool()
        prefix: list[np.ndarray] = []
        try:
            inside = bool(self.p.grid.contains(start)) and self.occupied[tuple(self.p.grid.index_of(start))]
            if inside:
                near = astar.nearest_free_cell(self.p.grid, self.occupied, start)
                if near is not None and np.linalg.norm(near - start) <= 2.0 * self.p.inflation(self.o):
                    prefix, start = [self.tool()], near
            res = astar.plan_path(self.p.grid, self.occupied, start, self.goal, shortcut=self.o.shortcut)
        except (NoPath, OutsideGrid) as exc:
            self.astar_ms.append((time.perf_counter() - t0) * 1e3)
            self._hold(t, f"A* found no path ({why}): {exc}")
            return False
        ms = (time.perf_counter() - t0) * 1e3
        self.astar_ms.append(ms)
        self.waypoints = np.vstack([*prefix, res.waypoints]) if prefix else res.waypoints
        self.k = 1 if len(self.waypoints) > 1 else 0
        self.targets = []
        self.steps_since_replan = 0
        self._emit("replan", t, why, ms, length_m=res.length_m)
        return True

    def _ik_step(self, x: np.ndarray, q_from: np.ndarray | None = None) -> np.ndarray:
        """Eq. 5: theta_k = theta_{k-1} + J^+(theta_{k-1}) (x_k - F(theta_{k-1})), iterated
        from ``q_from`` (default: the current configuration)."""
        q = pseudo_inverse_steps(
            self.robot, self.q if q_from is None else q_from, x, self.o.ik_iterations, 1e-5
        )
        return np.clip(q, self.robot.lower, self.robot.upper)

    def _free(self, q: np.ndarray, obstacles: collision.ObstacleSet, safety: float | None = None) -> bool:
        """FCL's verdict (obstacles, self, plane), with layer (a) first: FCL only on the pairs it leaves open."""
        d = self.o.safety_distance if safety is None else safety
        return collision.free_config(self.robot, q, obstacles, d, self.checker)

    def _motion_free(
        self, q0: np.ndarray, q1: np.ndarray, obstacles: collision.ObstacleSet, safety: float | None = None
    ) -> bool:
        d = self.o.safety_distance if safety is None else safety
        ok, _ = collision.motion_free(self.robot, q0, q1, obstacles, d, checker=self.checker)
        return bool(ok)

    def _keep_distance(self, obstacles: collision.ObstacleSet) -> tuple[float, float]:
        """(distance a motion from the current configuration must keep [m], its clearance [m]).

        Paper mode: the safety distance d_s. Adaptive mode: d_s too, unless the required
        separation has grown under the arm (a person's approach speed rose, so the grown,
        predicted obstacles now reach within d_s of the configuration it already has). Then a
        motion may not come closer than the arm already is (less 1 mm, the conservative
        layer's tolerance; OMRM's transition rule): moving away or alongside is allowed, and
        the per-tick speed limit keeps the true S_p meanwhile (it holds the arm when even the
        speed-independent part is not kept). Without this, every new frame of a person who
        stays near made the re-check of the committed motion fail at its first sample, and
        the arm reconfigured once per control tick (32 times on hover-near-path).
        """
        d_s = self.o.safety_distance
        if not self.adaptive or not len(obstacles):
            return d_s, float("inf")
        status, touching, d0 = collision.clearance_state(self.robot, self.q, obstacles, d_s)
        if status == collision.FREE or d0 >= d_s or touching or d0 <= 2e-3:
            return d_s, d0
        return d0 - 1e-3, d0

    def _step_ok(self, q1: np.ndarray, obstacles: collision.ObstacleSet, keep: float, d0: float) -> bool:
        """The eq. 5 step q1 and the motion to it keep ``keep`` [m]; when the arm is inside d_s
        already (``keep < d_s``), q1 must also end no closer than the arm is now (``d0``)."""
        d_s = self.o.safety_distance
        end = d_s if keep >= d_s else min(d_s, d0)
        return self._free(q1, obstacles, end) and self._motion_free(self.q, q1, obstacles, keep)

    def _decide(self, obstacles: collision.ObstacleSet, t: float) -> bool:
        """Choose the joint target for the current waypoint. False when the arm must hold."""
        assert self.waypoints is not None
        x = self.waypoints[self.k]
        d_s = self.o.safety_distance
        if self.adaptive:
            # The nominal tracking solution advances along every waypoint, reconfigured or not.
            q_nom = self._ik_step(x, self.q_nominal)
            self.q_nominal = q_nom
            band = self.o.adaptive.hysteresis_m
            if self.reconfigured:
                keep, d0 = self._keep_distance(obstacles)
                if self._free(q_nom, obstacles, d_s + band):
                    # Clear of the trigger by the whole band: head back to the nominal family,
                    # at most return_step_rad of extra joint motion per waypoint, so the return
                    # rides along the path instead of stopping it; every blend reaches x_k and
                    # is checked like any step.
                    q_ik = self._ik_step(x)
                    gap = q_nom - q_ik
                    m = float(np.max(np.abs(gap)))
                    step = self.o.adaptive.return_step_rad
                    q_back = q_nom if m <= step else self._ik_step(x, q_ik + gap * (step / m))
                    if self._step_ok(q_back, obstacles, keep, d0):
                        if not self.returning:
                            self._emit(
                                "return",
                                t,
                                f"nominal configuration clear by {band * 100:.0f} cm more than required at waypoint {self.k}",
                                q_old=self.q.tolist(),
                                q_nominal=q_nom.tolist(),
                            )
                        self.returning = m > step
                        self.reconfigured = self.returning
                        self.targets = [q_back]
                        return True
                elif self._free(q_nom, obstacles):
                    self.returns_deferred += 1  # free, but inside the band: stay (no chatter)
                self.returning = False
            q_ik = self._ik_step(x)
            keep, d0 = self._keep_distance(obstacles)
            if self._step_ok(q_ik, obstacles, keep, d0):
                if keep < d_s and not (
                    self._free(q_ik, obstacles) and self._motion_free(self.q, q_ik, obstacles)
                ):
                    self.reconfigurations_avoided += 1  # a single-threshold trigger would fire here
                self.targets = [q_ik]
                if not self.reconfigured:
                    self.q_nominal = q_ik  # the arm is on the nominal chain
                return True
        else:
            q_ik = self._ik_step(x)
            if self._free(q_ik, obstacles) and self._motion_free(self.q, q_ik, obstacles):
                self.targets = [q_ik]
                return True
        t0 = time.perf_counter()
        res = self._omrm_pick(x, obstacles)
        k0, tool0 = self.k, self.tool()
        if self.adaptive and self.o.adaptive.ahead_queries and res.ok and res.q is not None:
            res = self._reach_ahead(res, obstacles)
        ms = (time.perf_counter() - t0) * 1e3
        self.omrm_ms.append(ms)
        if res.ok and res.q is not None:
            for i in range(k0 + 1, self.k + 1):  # waypoints the reconfiguration skips
                self.q_nominal = self._ik_step(self.waypoints[i], self.q_nominal)
            # OMRM checked its transition through ``via`` when it gives one (the straight
            # motion to res.q may collide): follow that path, not the straight line.
            self.targets = [res.q] if res.via is None else [np.asarray(res.via, dtype=float), res.q]
            self.reconfigured, self.returning = True, False
            self._emit(
                "reconfigure",
                t,
                f"body would collide at waypoint {k0}; OMRM picked candidate {res.checked} of {res.candidates}"
                + (f" for waypoint {self.k}, {self.k - k0} ahead" if self.k > k0 else ""),
                ms,
                q_old=self.q.tolist(),
                q_new=res.q.tolist(),
                joint_change=res.joint_change_mean_abs,
                via=None if res.via is None else np.asarray(res.via).tolist(),
                waypoints_ahead=self.k - k0,
                corridor=np.vstack([tool0[None, :], self.waypoints[k0 : self.k + 1]]).tolist(),
            )
            return True
        t0 = time.perf_counter()
        fb = fallback.plan_to_target(
            self.p.database,
            self.q,
            x,
            obstacles,
            safety=self.o.safety_distance,
            time_limit_s=self.o.fallback_time_s,
            checker=self.checker,
        )
        ms = (time.perf_counter() - t0) * 1e3
        if fb.ok and fb.path is not None and len(fb.path) > 1:
            self.targets = [np.asarray(p, dtype=float) for p in fb.path[1:]]
            self.reconfigured, self.returning = True, False
            self._emit("fallback", t, f"OMRM: {res.reason}; RRT-Connect path of {len(fb.path)} states", ms)
            return True
        self._hold(
            t, f"no safe configuration for waypoint {self.k}: OMRM: {res.reason}; fallback: {fb.reason}"
        )
        return False

    def _omrm_pick(self, x: np.ndarray, obstacles: collision.ObstacleSet) -> omrm.OMRMResult:
        """OMRM for the tool position ``x`` (3,) [m] from the current configuration."""
        if self.adaptive and self.o.adaptive.hysteresis_m > 0:
            # Pick with more clearance than the trigger needs, so the new family stays safe.
            # (Trying a wider pick first, with room to pass the person at full speed, changed
            # nothing on the shipped scenarios: such candidates are far away in joint space,
            # and reaching them costs more than the slower pass; it only tripled OMRM's time.)
            wide = replace(
                self.o.omrm, safety_distance=self.o.omrm.safety_distance + self.o.adaptive.hysteresis_m
            )
            res = omrm.reconfigure(self.p.database, self.q, x, obstacles, wide, checker=self.checker)
            if res.ok:
                return res
        return omrm.reconfigure(self.p.database, self.q, x, obstacles, self.o.omrm, checker=self.checker)

    def _reach_ahead(self, res: omrm.OMRMResult, obstacles: collision.ObstacleSet) -> omrm.OMRMResult:
        """The reconfiguration to use instead of ``res`` (the one for waypoint k): OMRM's pick
        for a waypoint ahead, reached while the tool advances along the path, when it keeps
        the tool in the A* corridor and is expected to reach the goal sooner
        (:func:`planner.hybrid.ahead.choose`). Sets ``self.k`` to the waypoint the answer reaches."""
        assert self.waypoints is not None and res.q is not None
        wp, picks = self.waypoints, {self.k: res}

        def transition(r: omrm.OMRMResult) -> np.ndarray | None:
            if not r.ok or r.q is None:
                return None
            return np.array([r.q] if r.via is None else [r.via, r.q], dtype=float)

        def pick(j: int) -> np.ndarray | None:
            picks[j] = self._omrm_pick(wp[j], obstacles)
            return transition(picks[j])

        first = transition(res)
        assert first is not None
        self.k = ahead.choose(
            self.robot, self.q, self.tool(), wp, self.k, first,
            pick=pick,
            free_run=lambda q, j, limit: self._free_run(q, j, obstacles, limit),
            max_joint_speed=self.o.max_joint_speed,
            max_tool_speed=self.o.max_tool_speed,
            corridor_m=self.o.ee_clearance,
            queries=self.o.adaptive.ahead_queries,
            horizon=self.o.replan_every,
        )  # fmt: skip
        return picks[self.k]

    def _free_run(self, q: np.ndarray, j: int, obstacles: collision.ObstacleSet, limit: int) -> int:
        """How many of the (at most ``limit``) waypoints after ``j`` the eq. 5 chain from ``q``
        (6,) [rad] (at waypoint ``j``) tracks before a step or its motion would not be free."""
        assert self.waypoints is not None
        n = 0
        for i in range(j + 1, min(j + 1 + limit, len(self.waypoints))):
            q1 = self._ik_step(self.waypoints[i], q)
            if not (self._free(q1, obstacles) and self._motion_free(q, q1, obstacles)):
                break
            q, n = q1, n + 1
        return n

    def _hold(self, t: float, reason: str) -> None:
        """Hold still. One ``hold`` event per protective stop (and per change of its cause:
        the text before the first colon), not one per tick of it."""
        cause = reason.split(":", 1)[0]
        if not self._was_holding or self.hold_reason is None or self.hold_reason.split(":", 1)[0] != cause:
            self._emit("hold", t, reason)
        self.state = "holding"
        self.hold_reason = reason
        self.speed_scale = 0.0

    # --- one control tick ------------------------------------------------------------------
    def take_timings(self) -> tuple[list[float], list[float]]:
        """(A* times, OMRM times) [ms] since the last call; without ``keep_history`` they are then dropped."""
        seen_a, seen_o = self._taken
        astar, om = self.astar_ms[seen_a:], self.omrm_ms[seen_o:]
        if self.keep_history:
            self._taken = (len(self.astar_ms), len(self.omrm_ms))
        else:
            self.astar_ms.clear()
            self.omrm_ms.clear()
        return astar, om

    def step(
        self, obstacles: Sequence[Obstacle] | collision.ObstacleSet, dt: float, *, t: float | None = None
    ) -> StepResult:
        """Advance one control tick of ``dt`` [s] against the newest ``obstacles``.

        Returns the commanded configuration; when no safe motion exists it equals the
        current one (the arm holds) and the events say why.
        """
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidInput(f"dt must be > 0 [s], got {dt}")
        self.t = self.t + dt if t is None else float(t)
        n_events = len(self.events)
        world = collision.ObstacleSet.from_obstacles(obstacles)  # validated and packed once per tick
        if self.state in ("goal_reached", "failed"):
            return self._result(world, n_events)
        prior_scale, self.speed_scale = self.speed_scale, 1.0
        view = None
        if self.separation is not None:
            current = list(world.obstacles)
            view = adaptive.assess(
                self.robot,
                self.q,
                current,
                self.separation,
                self.o.adaptive,
                safety_distance=self.o.safety_distance,
                dt=dt,
                floor=self._held_floor(current),
            )
            self._hold_requirements(current, view.required_static)
            obstacles, obstacle_list = view.check_world, view.check_obstacles
        else:
            obstacles, obstacle_list = world, list(world.obstacles)
        was_holding = self.state == "holding"
        self._was_holding = was_holding
        self.state = "running"

        occ = astar.occupancy(self.p.grid, obstacle_list, self.p.inflation(self.o))
        changed = self.occupied is None or not np.array_equal(occ, self.occupied)
        self.occupied = occ
        if self.waypoints is None:
            if not self._replan(self.t, "initial path"):
                return self._result(world, n_events)
        elif changed and astar.first_blocked(self.p.grid, occ, self.waypoints, self.k) is not None:
            if not self._replan(self.t, "new obstacle state blocks the path"):
                return self._result(world, n_events)
        elif not self.targets and self.steps_since_replan >= self.o.replan_every:
            if not self._replan(self.t, f"periodic re-plan (every {self.o.replan_every} steps)"):
                return self._result(world, n_events)
        assert self.waypoints is not None

        if not self.targets:
            if not self._decide(obstacles, self.t):
                return self._result(world, n_events)
            self.verified_key = _world_key(obstacle_list)

        key = _world_key(obstacle_list)
        if key != self.verified_key:
            # The world changed under the committed motion: re-check the part the arm is about
            # to cover (the whole motion once that part reaches the target).
            look = self._lookahead()
            keep, _ = self._keep_distance(obstacles)
            free = self._motion_free(self.q, look, obstacles, keep)
            if free and keep < self.o.safety_distance and not self._motion_free(self.q, look, obstacles):
                self.reconfigurations_avoided += 1  # a single-threshold re-check would reconfigure
            if not free:
                self.targets = []
                if not self._decide(obstacles, self.t):
                    return self._result(world, n_events)
                self.verified_key = key  # _decide checked the new motion in full
            elif np.array_equal(look, self.targets[0]):
                self.verified_key = key
        q_next = self._advance(dt)
        if view is not None:
            limited = self._speed_limit(q_next, dt, view, prior_scale)
            if limited is None:
                return self._result(world, n_events)
            q_next = limited
        if was_holding:
            self._emit("resume", self.t, "a safe motion exists again")
            self.hold_reason = None
        self.q = q_next
        if np.allclose(self.q, self.targets[0], atol=1e-9):
            self.targets.pop(0)
            if not self.targets:
                self._waypoint_reached()
        return self._result(world, n_events)

    def _held_floor(self, obstacles: Sequence[Obstacle]) -> list[float]:
        """Each obstacle's largest S_static over the last ``hold_s`` [m] (0 when new)."""
        horizon = self.t - self.o.adaptive.hold_s
        out = []
        for ob in obstacles:
            past = [v for t, v in self._held.get(ob.id, ()) if t > horizon]
            out.append(max(past, default=0.0))
        return out

    def _hold_requirements(self, obstacles: Sequence[Obstacle], required: np.ndarray) -> None:
        horizon = self.t - self.o.adaptive.hold_s
        held = {}
        for ob, s in zip(obstacles, required.tolist(), strict=True):
            held[ob.id] = [(t, v) for t, v in self._held.get(ob.id, ()) if t > horizon] + [(self.t, s)]
        self._held = held

    def _lookahead(self) -> np.ndarray:
        """The part of the committed motion the arm can cover within ``recheck_horizon_s``.

        When the world changes, only this part is re-checked before the tick is executed (the
        rest is re-checked on later ticks as the arm gets there), which bounds the work per
        tick instead of re-walking a long transition at every new obstacle frame.
        """
        dq = self.targets[0] - self.q
        reach = self.o.max_joint_speed * self.o.recheck_horizon_s
        m = float(np.max(np.abs(dq)))
        return self.targets[0] if m <= reach else self.q + dq * (reach / m)

    def _advance(self, dt: float) -> np.ndarray:
        """The configuration one tick closer to the current target at bounded speed."""
        dq = self.targets[0] - self.q
        scale = 1.0
        max_abs = float(np.max(np.abs(dq)))
        if max_abs > self.o.max_joint_speed * dt:
            scale = self.o.max_joint_speed * dt / max_abs
        # Bound the tool speed with the local Jacobian (first order).
        v = float(np.linalg.norm(K.jacobian(self.robot, self.q)[0] @ (dq * scale)))
        if v > self.o.max_tool_speed * dt:
            scale *= self.o.max_tool_speed * dt / v
        return self.targets[0].copy() if scale >= 1.0 else self.q + dq * scale

    def _speed_limit(
        self, q_next: np.ndarray, dt: float, view: adaptive.SafetyView, prior_scale: float
    ) -> np.ndarray | None:
        """Scale the tick's motion to the adaptive mode's speed limit (the directed speed
        towards each person, :func:`planner.safety.adaptive.speed_scale`); None when the arm must hold."""
        assert self.separation is not None
        scale = adaptive.speed_scale(self.robot, view, self.q, (q_next - self.q) / dt, self.separation, dt)
        if scale < self.o.adaptive.min_speed_scale:
            self._hold(self.t, "speed and separation monitoring: a person is within the protective distance")
            return None
        if scale < 1.0:
            if prior_scale >= 1.0:
                self._emit("slow", self.t, f"speed scaled to {scale:.0%} to keep the protective distance")
            self.slowed_ticks += 1
        self.speed_scale = scale
        return q_next if scale >= 1.0 else self.q + (q_next - self.q) * scale

    def _waypoint_reached(self) -> None:
        assert self.waypoints is not None
        x = self.waypoints[self.k]
        tool = self.tool()
        self.tracking_error.append(float(np.linalg.norm(tool - x)))
        self.steps += 1
        self.steps_since_replan += 1
        if self.k >= len(self.waypoints) - 1:
            if np.linalg.norm(tool - self.goal) <= max(self.o.goal_tolerance, self.p.database.header.cell_m):
                self.state = "goal_reached"
                self._emit(
                    "goal_reached",
                    self.t,
                    f"tool {np.linalg.norm(tool - self.goal) * 1e3:.2f} mm from the goal",
                )
            return
        self.k += 1

    def _result(self, obstacles: collision.ObstacleSet, n_events: int) -> StepResult:
        segs = K.capsule_segments(self.robot, self.q)
        clearance = (
            float(collision.min_clearance(self.robot, segs, obstacles)[0]) if obstacles else float("inf")
        )
        events = tuple(self.events[n_events:])
        if not self.keep_history:
            self.events.clear()
        return StepResult(
            q=self.q.copy(),
            tool=self.tool(),
            state=self.state,
            events=events,
            waypoint=None
            if self.waypoints is None
            else self.waypoints[min(self.k, len(self.waypoints) - 1)].copy(),
            clearance=clearance,
            speed_scale=self.speed_scale,
        )
