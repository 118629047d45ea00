"""Human-aware safety beyond the paper: ISO/TS 15066 separation, prediction, speed limits.

The paper (section VII) names its own limits: a fixed safety distance, no prediction of
human motion, and reconfigurations that repeat while a person barely moves. In ``adaptive``
mode the hybrid planner replaces the fixed distance by this module's view of the world,
recomputed every control tick:

- **People and objects.** Speed and separation monitoring applies to obstacles whose
  ``role`` is ``"person"`` (the default for anything unknown); an ``"object"`` (a box on the
  table) is kept at the fixed safety distance, predicted like everything else.
- **Required separation.** Towards each person the planner must keep the protective
  separation distance S_p of ISO/TS 15066 (:mod:`planner.safety.separation`). It is split into a
  part that does not depend on the robot's speed, ``S_static = v_h (T_r + T_s) + C + Z_d +
  Z_r`` (floored at the fixed safety distance), and the robot's part ``v_r T_r + S_s``.
- **Configurations and motions** are checked against the *predicted* obstacles
  (:func:`planner.safety.prediction.predict` over ``horizon_s``) grown by ``S_static - d_s`` plus
  the room to move at ``creep_speed_mps``, with the planner's safety distance ``d_s``: a
  configuration passes when it keeps that distance from wherever the person may be within
  the horizon. A person moving away has
  ``v_h = 0`` and sweeps away from the arm, so it does not trigger anything. The same grown
  obstacles feed A*'s occupancy.
- **Speed.** The robot's part of S_p is kept by limiting its speed (speed and separation
  monitoring, :func:`speed_scale`): the tick's motion is scaled by the largest ``s <= 1``
  with ``s (v dt + v_i (T_r + T_s / 2)) <= c_i - S_static_i`` for every person i, with the
  conservative clearance ``c_i`` now, the omnidirectional speed ``v``
  (:func:`planner.safety.separation.robot_speed`: no point moves farther than ``v dt`` in the tick)
  and the directed speed ``v_i`` towards person i (:func:`planner.safety.separation.directed_speeds`,
  the standard's v_r; both scale with s). After the tick the clearance is at least
  ``c_i - s v dt >= S_static_i + s v_i T_r + s v_i T_s / 2 >= S_p_i`` (the stopping distance
  ``S_s = min(v_r T_s / 2, S_s_max)`` never exceeds ``v_r T_s / 2``). An arm moving away
  from or past a person keeps (almost) no speed-dependent distance to them. Where the scale
  is below ``min_speed_scale``, the arm holds (a protective stop): a stationary arm keeps no
  speed-dependent distance.
- **A steady threshold.** The checks grow each person by the largest ``S_static`` it had
  over the last ``hold_s`` seconds (the speed limit uses the current one). A hovering hand's
  tremor, or motion-capture noise, makes its measured approach speed flip between 0 and a
  few cm/s from frame to frame, and ``S_h = v_h (T_r + T_s)`` with it: without the hold the
  grown obstacles breathe at the frame rate and a configuration near the threshold passes
  and fails by turns.
- **Hysteresis** (:mod:`planner.hybrid`). A reconfiguration picks its configuration with
  ``hysteresis_m`` more clearance than the trigger requires (else at the trigger), so the
  arm stays in the new configuration family while it remains safe; it returns to the
  nominal tracking solution only when that is clear by ``hysteresis_m`` more than required,
  at most ``return_step_rad`` further per waypoint. A configuration the required separation
  grew under (a person's approach speed rose) keeps moving as long as its motion comes no
  closer, under the speed limit, instead of reconfiguring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner import collision
from planner.errors import InvalidInput
from planner.obstacles import Obstacle
from planner.robot import RobotModel
from planner.safety.prediction import predict
from planner.safety.separation import (
    SeparationParams,
    directed_speeds,
    params_from_robot,
    robot_speed,
    separation_margins,
)


@dataclass(frozen=True)
class AdaptiveOptions:
    """Settings of the adaptive safety mode.

    Attributes:
        horizon_s: prediction horizon [s] of the obstacles' constant-velocity motion.
        hysteresis_m: extra clearance [m] a reconfiguration's configuration must keep.
        min_speed_scale: below this fraction of the nominal speed the arm holds instead.
        creep_speed_mps: configurations must leave room for the arm to move at least this
            fast [m/s]: they are checked against ``S_static + creep (T_r + T_s / 2 + dt)``,
            so a configuration the planner accepts never forces a protective stop by itself.
        hold_s: the checks use each person's largest speed-independent separation of the
            last ``hold_s`` [s] (0: the current one).
        return_step_rad: on the way back to the nominal solution, each waypoint's target
            moves at most this much [rad] (largest joint) further towards it than the eq. 5
            step would: the return rides along the path instead of stopping the arm.
        ahead_queries: a reconfiguration also asks OMRM, at most this many times, for the
            waypoint the tool could reach at full speed while the previous pick's joint
            motion lasts (:mod:`planner.hybrid.ahead`), and takes the pick expected to reach the
            goal first; 0 reconfigures at the current waypoint only.
        params: the ISO/TS 15066 constants; None takes the robot's ``safety:`` settings.
    """

    horizon_s: float = 0.5
    hysteresis_m: float = 0.05
    min_speed_scale: float = 0.02
    creep_speed_mps: float = 0.05
    hold_s: float = 0.2
    return_step_rad: float = 0.05
    ahead_queries: int = 4
    params: SeparationParams | None = None

    def __post_init__(self) -> None:
        for name in (
            "horizon_s", "hysteresis_m", "min_speed_scale", "creep_speed_mps", "hold_s",
            "return_step_rad",
        ):  # fmt: skip
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise InvalidInput(f"{name} must be a finite number >= 0, got {v}")
        if self.ahead_queries < 0:
            raise InvalidInput(f"ahead_queries must be >= 0, got {self.ahead_queries}")
        if self.min_speed_scale > 1:
            raise InvalidInput(f"min_speed_scale must be <= 1, got {self.min_speed_scale}")


@dataclass(frozen=True)
class SafetyView:
    """The world as the adaptive mode checks it at one tick.

    Attributes:
        check_obstacles: predicted copies grown by ``S_static - d_s`` (checks and A*).
        check_world: the same, packed for the collision layer.
        required_static: (M,) S_static per obstacle now [m] (the speed limit's).
        planning_static: (M,) the separation the checks grew each obstacle for [m] (at least
            ``required_static``; the held value for people).
        clearance: (M,) conservative clearance of the current configuration [m].
        speed_limit: largest robot speed [m/s] in *any* direction that keeps every person's
            S_p this tick (inf without people); :func:`speed_scale` allows more when the arm
            does not move towards them.
        planning_static: see above.
        people: the P people among the current (not predicted) obstacles.
        slack: (P,) clearance minus S_static towards each of them [m] (< 0: too close).
    """

    check_obstacles: list[Obstacle]
    check_world: collision.ObstacleSet
    required_static: np.ndarray
    clearance: np.ndarray
    speed_limit: float
    planning_static: np.ndarray
    people: tuple[Obstacle, ...] = ()
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))


def separation_params(robot: RobotModel, options: AdaptiveOptions, floor_m: float) -> SeparationParams:
    """The options' ISO/TS 15066 constants (or the robot's), floored at ``floor_m`` [m]."""
    from dataclasses import replace

    p = options.params or params_from_robot(robot)
    return replace(p, min_distance_m=max(p.min_distance_m, floor_m))


def assess(
    robot: RobotModel,
    q: np.ndarray,
    obstacles: Sequence[Obstacle],
    params: SeparationParams,
    options: AdaptiveOptions,
    *,
    safety_distance: float,
    dt: float,
    floor: Sequence[float] | None = None,
) -> SafetyView:
    """The adaptive mode's view of ``obstacles`` for the configuration ``q`` (6,) [rad].

    ``floor`` (M,) [m]: a separation the checks must grow each obstacle for at least (the
    held value of :class:`AdaptiveOptions`' ``hold_s``); the speed limit ignores it.
    """
    if not obstacles:
        empty = collision.ObstacleSet.from_obstacles([])
        return SafetyView([], empty, np.zeros(0), np.zeros(0), math.inf, np.zeros(0))
    people = np.array([o.role == "person" for o in obstacles])
    required = np.full(len(obstacles), safety_distance)
    if people.any():
        persons = [o for o in obstacles if o.role == "person"]
        required[people] = separation_margins(robot, q, np.zeros(robot.n_joints), persons, params)
    segs = collision.segments(robot, q)
    clearance = np.array(
        [
            collision.min_clearance(robot, segs, collision.ObstacleSet.from_obstacles([o]))[0]
            for o in obstacles
        ]
    )
    per_speed = params.reaction_time_s + params.stopping_time_s / 2.0 + dt
    creep = options.creep_speed_mps * per_speed
    planning = required if floor is None else np.maximum(required, np.asarray(floor, dtype=float))
    grown: list[Obstacle] = []
    for ob, s, person in zip(obstacles, planning, people, strict=True):
        margin = max(float(s) - safety_distance, 0.0) + (creep if person else 0.0)
        for copy in predict([ob], options.horizon_s):
            grown.append(copy.inflated(margin) if margin > 0 else copy)
    # Speed and separation monitoring applies to people; objects keep the fixed distance.
    slacks = (clearance - required)[people]
    slack = float(np.min(slacks)) if people.any() else math.inf
    limit = max(slack, 0.0) / per_speed if math.isfinite(slack) else math.inf
    return SafetyView(
        grown,
        collision.ObstacleSet.from_obstacles(grown),
        required,
        clearance,
        limit,
        planning,
        tuple(o for o in obstacles if o.role == "person"),
        slacks,
    )


def speed_scale(
    robot: RobotModel,
    view: SafetyView,
    q: np.ndarray,
    dq: np.ndarray,
    params: SeparationParams,
    dt: float,
) -> float:
    """Largest fraction ``s`` in [0, 1] of the joint velocity ``dq`` (6,) [rad/s] at ``q``
    (6,) [rad] that keeps every person's S_p after a tick of ``dt`` [s] (module docstring):
    ``s (v dt + v_i (T_r + T_s / 2)) <= slack_i`` with the omnidirectional speed v and the
    directed speed v_i towards person i. 1 without people or at rest; 0 when a person is
    already inside S_static and the arm would move.
    """
    if not view.people:
        return 1.0
    v = robot_speed(robot, q, dq)
    if v == 0.0:
        return 1.0
    v_dir = directed_speeds(robot, q, dq, view.people, min_gap_m=params.constant_m)
    need = v * dt + v_dir * (params.reaction_time_s + params.stopping_time_s / 2.0)  # [m] per unit s
    room = np.maximum(view.slack, 0.0)
    return float(min(1.0, np.min(room / need)))
