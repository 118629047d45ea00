"""An independent check of an executed joint trajectory against a time-varying world.

It does not use the planner's collision layer: the robot is rebuilt from the URDF's own
collision *cylinders* (not the planner's capsules) as python-fcl objects, the obstacles as
python-fcl shapes, and every tick of the trajectory is subdivided so that no point of the
arm moves more than ``max_step_m`` between two checks, with the obstacles interpolated to
the time of each sub-step. :func:`separation_check` computes the robot's part of ISO/TS
15066's S_p from the executed trajectory itself (finite differences of points on those
cylinders), not with the planner's directed-speed bound.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import fcl
import numpy as np
import yourdfpy

from planner import kinematics as K
from planner.obstacles import Obstacle
from planner.robot import RobotModel


@dataclass(frozen=True)
class Verification:
    collisions: int  # sub-steps where a link touches or penetrates an obstacle
    safety_violations: int  # sub-steps closer than the safety distance
    min_clearance_m: float  # smallest link-obstacle distance seen (0 when touching)
    samples: int
    first_collision_t: float | None
    # (T,) [m] per tick i: the smallest link-obstacle distance over the sub-steps in
    # (t[i-1], t[i]] (tick 0: q[0] alone); inf where no obstacle is present.
    tick_clearance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _urdf_cylinders(robot: RobotModel) -> list[tuple[int, np.ndarray, float, float]]:
    """(chain frame, frame_T_cylinder, radius, length) for every URDF collision cylinder."""
    urdf = yourdfpy.URDF.load(str(robot.urdf_path), build_scene_graph=True, load_meshes=False)
    urdf.update_cfg(np.zeros(robot.n_joints))
    out = []
    for link in urdf.robot.links:
        for c in link.collisions:
            cyl = c.geometry.cylinder
            if cyl is None:
                continue
            # Attach to the nearest chain frame: the link itself or its fixed ancestor.
            frame = None
            for i, name in reversed(list(enumerate(robot.frame_names))):
                T = urdf.get_transform(link.name, name)
                if name == link.name or _is_fixed_descendant(urdf, link.name, name):
                    frame = (i, T)
                    break
            if frame is None:
                raise ValueError(f"link {link.name!r} is not attached to the chain")
            origin = np.eye(4) if c.origin is None else np.asarray(c.origin)
            out.append((frame[0], frame[1] @ origin, float(cyl.radius), float(cyl.length)))
    return out


def _link_objects(
    robot: RobotModel,
) -> tuple[list[tuple[int, np.ndarray, float, float]], list[fcl.CollisionObject]]:
    """The URDF's collision cylinders (:func:`_urdf_cylinders`) and one FCL object for each, unposed."""
    cylinders = _urdf_cylinders(robot)
    links = [fcl.CollisionObject(fcl.Cylinder(r, ln), fcl.Transform()) for _, _, r, ln in cylinders]
    return cylinders, links


def _is_fixed_descendant(urdf: yourdfpy.URDF, link: str, ancestor: str) -> bool:
    parent_of = {j.child: j for j in urdf.robot.joints}
    while link in parent_of:
        j = parent_of[link]
        if j.type != "fixed":
            return False
        link = j.parent
        if link == ancestor:
            return True
    return False


def _fcl_obstacle(o: Obstacle) -> fcl.CollisionObject:
    if o.kind == "box":
        geom = fcl.Box(*o.size)
    elif o.kind == "sphere":
        geom = fcl.Sphere(o.radius)
    elif o.kind == "cylinder":
        geom = fcl.Cylinder(o.radius, o.length)
    else:
        geom = fcl.Capsule(o.radius, o.length)
    return fcl.CollisionObject(geom, fcl.Transform(o.rotation, o.position))


def verify_trajectory(
    robot: RobotModel,
    times: np.ndarray,
    q: np.ndarray,
    obstacles_at: Callable[[float], Sequence[Obstacle]],
    safety_distance: float,
    max_step_m: float = 0.005,
) -> Verification:
    """Count collisions of the executed motion ``q`` (T, 6) at ``times`` (T,) [s]."""
    cylinders, links = _link_objects(robot)
    lever = 1.5  # [m] bound on any arm point's distance from any joint axis (UR10e reach + tool)
    collisions = violations = samples = 0
    min_clear = np.inf
    first: float | None = None
    per_tick = np.full(len(times), np.inf)
    for i in range(len(times)):
        if i == 0:
            qs, ts = q[:1], times[:1]
        else:
            n = max(1, int(np.ceil(np.abs(q[i] - q[i - 1]).sum() * lever / max_step_m)))
            s = np.linspace(0.0, 1.0, n + 1)[1:, None]
            qs = q[i - 1] + s * (q[i] - q[i - 1])
            ts = times[i - 1] + s[:, 0] * (times[i] - times[i - 1])
        frames = K.link_frames(robot, qs)
        for qi in range(len(qs)):
            world = obstacles_at(float(ts[qi]))
            samples += 1
            if not world:
                continue
            obs = [_fcl_obstacle(o) for o in world]
            d_min = np.inf
            for link, (frame, frame_T_cyl, _, _) in zip(links, cylinders, strict=True):
                T = frames[qi, frame] @ frame_T_cyl
                link.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                for ob in obs:
                    if fcl.collide(link, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
                        d = 0.0
                    else:
                        d = fcl.distance(link, ob, fcl.DistanceRequest(), fcl.DistanceResult())
                    d_min = min(d_min, max(d, 0.0))
            min_clear = min(min_clear, d_min)
            per_tick[i] = min(per_tick[i], d_min)
            if d_min <= 0.0:
                collisions += 1
                first = float(ts[qi]) if first is None else first
            if d_min < safety_distance:
                violations += 1
    return Verification(collisions, violations, float(min_clear), samples, first, per_tick)


@dataclass(frozen=True)
class SeparationCheck:
    """ISO/TS 15066 separation of an executed trajectory, tick by tick.

    A violation is a tick in which the arm moves while some person is closer than the
    protective separation distance S_p for that tick, or some object closer than the fixed
    safety distance. A stationary arm violates nothing: holding is the protective stop the
    standard asks for. S_p is ``S_static + v_r T_r + min(v_r T_s / 2, S_s_max)`` with
    ``S_static = max(v_h (T_r + T_s) + C + Z_d + Z_r, floor)`` (the planner's approach speed
    ``v_h`` of the person, :func:`planner.safety.separation.separation_margins` at rest) and the
    robot's part computed here from the executed trajectory, not from the planner's formula:

    - ``violations``: ``v_r`` is the *directed* speed towards the person (ISO/TS 15066 clause
      5.5.4): over points every ``max_step_m`` along the axis of every URDF collision
      cylinder, the largest ``max(0, (p(t_i) - p(t_{i-1})) / dt . u)`` with ``u`` the unit
      vector from ``p(t_{i-1})`` towards the person's closest point (the negative
      central-difference gradient of :meth:`planner.obstacles.Obstacle.distance`); the
      fastest point's speed where a point is within C + Z_d + Z_r of the person;
    - ``omnidirectional_violations``: ``v_r`` is the fastest of those points' speed in any
      direction (the stricter reading the planner used before it kept directed speeds).
    """

    violations: int
    min_separation_m: float  # smallest obstacle distance while the arm moved
    min_required_separation_m: float  # smallest S_p while the arm moved
    min_margin_m: float  # smallest (distance - S_p) while the arm moved
    moving_ticks: int
    omnidirectional_violations: int = 0
    max_directed_speed_mps: float = 0.0  # largest v_r towards a person while the arm moved
    # Per person id: (T,) [m] arrays ``required`` (S_p) and ``separation`` (the measured
    # distance) at each tick the arm moved with that person present; NaN at the other ticks.
    people: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


def _axis_points(
    cylinders: list[tuple[int, np.ndarray, float, float]], frames: np.ndarray, step_m: float
) -> np.ndarray:
    """(P, 3) [m] points along every cylinder's axis, at most ``step_m`` apart, for one
    configuration's chain ``frames`` (F, 4, 4)."""
    out = []
    for frame, frame_T_cyl, _, length in cylinders:
        z = np.linspace(-length / 2.0, length / 2.0, max(2, int(np.ceil(length / step_m)) + 1))
        T = frames[frame] @ frame_T_cyl
        out.append(T[:3, 3] + z[:, None] * T[:3, 2])
    return np.concatenate(out)


def _towards(ob: Obstacle, p: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) unit vectors from the points ``p`` (P, 3) towards the obstacle's closest point,
    and their distances (P,) [m] (central differences of ``Obstacle.distance``)."""
    grad = np.stack(
        [(ob.distance(p + h * e) - ob.distance(p - h * e)) / (2.0 * h) for e in np.eye(3)], axis=1
    )
    n = np.linalg.norm(grad, axis=1, keepdims=True)
    return -grad / np.maximum(n, 1e-12), ob.distance(p)


def _required_separation(
    robot: RobotModel,
    q_prev: np.ndarray,
    world: list[Obstacle],
    before: np.ndarray,
    velocity: np.ndarray,
    params: object,
) -> tuple[np.ndarray, np.ndarray, float]:
    """S_p for every obstacle of ``world`` over one moving tick (see :class:`SeparationCheck`).

    Args:
        q_prev: (6,) [rad] the configuration at the tick's start.
        before: (P, 3) [m] the axis points at the tick's start.
        velocity: (P, 3) [m/s] their mean velocities over the tick.

    Returns:
        (W,) [m] S_p with the directed speed, (W,) [m] S_p with the omnidirectional speed
        (the fixed safety distance for objects in both), and the largest directed speed
        towards a person [m/s] (0 without people).
    """
    from planner.safety.separation import separation_margins

    t_r, t_s = float(params.reaction_time_s), float(params.stopping_time_s)  # type: ignore[attr-defined]
    s_max = float(params.max_stopping_distance_m)  # type: ignore[attr-defined]
    near = float(params.constant_m)  # type: ignore[attr-defined]
    fastest = float(np.max(np.linalg.norm(velocity, axis=1)))
    # S_p towards people; objects only need the fixed safety distance (the floor).
    floor = float(params.min_distance_m)  # type: ignore[attr-defined]
    static = np.full(len(world), floor)
    directed = np.zeros(len(world))
    people = [k for k, o in enumerate(world) if o.role == "person"]
    if people:
        static[people] = separation_margins(
            robot,
            q_prev,
            np.zeros_like(q_prev),
            [world[k] for k in people],
            params,  # type: ignore[arg-type]
        )
        for k in people:
            u, dist = _towards(world[k], before)
            directed[k] = (
                fastest if dist.min() < near else max(0.0, float(np.max(np.einsum("pi,pi->p", velocity, u))))
            )
    person = np.zeros(len(world), dtype=bool)
    person[people] = True
    required = np.where(person, static + directed * t_r + np.minimum(directed * t_s / 2.0, s_max), floor)
    required_omni = np.where(person, static + fastest * t_r + min(fastest * t_s / 2.0, s_max), floor)
    top = float(directed[people].max()) if people else 0.0
    return required, required_omni, top


def separation_check(
    robot: RobotModel,
    times: np.ndarray,
    q: np.ndarray,
    obstacles_at: Callable[[float], Sequence[Obstacle]],
    params: object,
    max_step_m: float = 0.005,
) -> SeparationCheck:
    """Check every moving tick of ``q`` (T, 6) at ``times`` (T,) against S_p (see the class)."""
    cylinders, links = _link_objects(robot)
    frames = K.link_frames(robot, q)
    violations = omni_violations = moving = 0
    min_sep = min_req = min_margin = np.inf
    top_dir = 0.0
    per_person: dict[str, dict[str, np.ndarray]] = {}
    points = _axis_points(cylinders, frames[0], max_step_m)
    for i in range(1, len(times)):
        dt = times[i] - times[i - 1]
        before, points = points, _axis_points(cylinders, frames[i], max_step_m)
        if dt <= 0 or np.array_equal(q[i], q[i - 1]):
            continue
        world = list(obstacles_at(float(times[i])))
        if not world:
            continue
        moving += 1
        velocity = (points - before) / dt  # (P, 3) [m/s] each point's speed over the tick
        required, required_omni, top = _required_separation(robot, q[i - 1], world, before, velocity, params)
        top_dir = max(top_dir, top)
        for link, (frame, frame_T_cyl, _, _) in zip(links, cylinders, strict=True):
            T = frames[i, frame] @ frame_T_cyl
            link.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        for ob, s_p, s_omni in zip(world, required, required_omni, strict=True):
            other = _fcl_obstacle(ob)
            d = min(
                0.0
                if fcl.collide(link, other, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                else fcl.distance(link, other, fcl.DistanceRequest(), fcl.DistanceResult())
                for link in links
            )
            min_sep, min_req, min_margin = (
                min(min_sep, d),
                min(min_req, float(s_p)),
                min(min_margin, d - float(s_p)),
            )
            violations += int(d < s_p)
            omni_violations += int(d < s_omni)
            if ob.role == "person":
                row = per_person.setdefault(
                    ob.id,
                    {"required": np.full(len(times), np.nan), "separation": np.full(len(times), np.nan)},
                )
                row["required"][i], row["separation"][i] = float(s_p), d
    return SeparationCheck(
        violations,
        float(min_sep),
        float(min_req),
        float(min_margin),
        moving,
        omni_violations,
        top_dir,
        per_person,
    )
