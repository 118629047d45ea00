"""Speed and separation monitoring: the protective separation distance of ISO/TS 15066.

ISO/TS 15066:2016 clause 5.5.4 (eq. 1-5) asks the robot to keep, towards every person, at
least the protective separation distance

    S_p = S_h + S_r + S_s + C + Z_d + Z_r

In the simplified constant-speed form used here (every term is [m], speeds [m/s], times [s]):

- ``S_h = v_h (T_r + T_s)``: the person keeps approaching at ``v_h`` while the system reacts
  (``T_r``: sensing + planning + control latency) and while the robot stops (``T_s``).
  ``v_h`` is the component of the person's velocity towards the robot; when that velocity is
  not measured, ISO/TS 15066 refers to ISO 13855 and its walking speed of 1.6 m/s.
- ``S_r = v_r T_r``: the robot keeps moving during the reaction time. ``v_r`` is the
  standard's *directed speed of the robot towards the operator*, per person
  (:func:`directed_speeds`).
- ``S_s``: the robot's stopping distance towards the person. With a constant deceleration
  from ``v_r`` to 0 in ``T_s`` it is ``v_r T_s / 2`` (the standard's v_s, the directed speed
  while stopping, falls from v_r along the same direction); it never exceeds the worst case
  the manufacturer publishes (or the arm's configured stopping-distance limit),
  ``max_stopping_distance_m``: ``S_s = min(v_r T_s / 2, max_stopping_distance_m)``.
- ``C``: intrusion distance (ISO 13855): how far a body part can reach into a sensing field
  before it is detected. Whole-body tracking with shape models (the person is a set of
  capsules/cylinders that contain the tracked body) detects the whole body, and the
  separation is measured to the shape's surface, so ``C = 0`` for this planner. A sensor that
  sees only part of the body (a light curtain, a torso marker) needs ISO 13855's ``C``.
- ``Z_d``: position uncertainty of the person as sensed (motion capture: a few mm).
- ``Z_r``: position uncertainty of the robot (encoders, calibration, link deflection).

The result is floored at ``min_distance_m`` (the paper's fixed safety distance, section IV,
is the special case ``v_h = v_r = 0``). ``separation_margins`` gives S_p per obstacle for the
current configuration and joint velocities; a tick is safe when the conservative clearance
to each obstacle (``collision.min_clearance``) is at least its S_p.

``v_h`` is the rate at which the gap between the obstacle and the nearest robot capsule
shrinks: the velocity's component along the direction of their closest pair (the derivative
of the distance between two convex sets when one translates), 0 for an obstacle moving away.

Conservative choices, on purpose:

- ``v_r`` towards a person is an upper bound on ``max(0, v(p) . u(p))`` over *every* point p
  of every capsule axis, not only the closest pair (u: the unit vector from p to the
  person's closest point), with a proven bound for the points between the ones evaluated
  (:func:`directed_speeds`); it bounds the rate at which the distance between any capsule
  and the person can shrink through the robot's motion, and it is never above the
  omnidirectional bound on every capsule point's speed (:func:`robot_speed`), which is used
  instead where the person is within ``C + Z_d + Z_r`` of a capsule (touching, or no
  direction to rely on).
- Under the standard's constant-speed form (each point keeps its velocity over ``T_r``,
  then decelerates along it over ``T_s``) that bound holds over the whole ``T_r + T_s``, not
  only now: along a straight line the distance to a convex shape is convex, so it shrinks by
  at most ``(v . u) t`` after t. The reasoning is on the sensed shapes; ``Z_d`` and ``Z_r``
  convert the final distance to the true bodies, as the standard adds them, so the
  direction needs no allowance for them.
- ``v_h`` is never below the true rate: the closest pair is found to a known tolerance and
  the direction error it allows is added (:func:`_approach_speeds`).
- ``T_s`` is the worst-case stopping time at full speed, also used at lower speeds.

Not modelled: accelerations (constant speeds over ``T_r + T_s``); the curvature of the
points' paths (a link point turning at ``w`` about a joint moves on an arc and leaves its
tangent line by about ``w |v| t^2 / 2`` after t, so its directed speed can grow while it
moves, where its speed does not: the directed ``v_r`` holds to first order in
``w (T_r + T_s)``, the omnidirectional one did not need that); and a person's speed-up
beyond the measured one (use ``velocity_known=False`` to assume the ISO walking speed).

Pure numpy. The forward kinematics here is a single-configuration version of
:func:`planner.kinematics.link_frames` with velocities from prefix sums of the joint twists
(the tests cross-check positions and bound finite differences). Cost per call (UR5e, on
the 2-core development box): about 50 µs kinematics, 85 µs approach speeds and 150 µs
directed speeds (300 µs for 4 obstacles; nothing at rest); both are vectorised over
obstacles, so they grow slowly with their number.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from planner.errors import InvalidInput, RobotModelError
from planner.obstacles import Obstacle
from planner.robot import RobotModel

ISO_13855_HUMAN_SPEED_MPS = 1.6
"""Walking speed [m/s] ISO 13855 assumes for a person whose speed is not measured."""

# Fractions along each capsule axis at which robot points are taken for the approach direction.
_AXIS_SAMPLES = np.linspace(0.0, 1.0, 9)
# Offsets (in sample spacings) tried around the best sample of the nearest capsule's axis.
_BRACKET = np.linspace(-1.0, 1.0, 65)


@dataclass(frozen=True, kw_only=True)
class SeparationParams:
    """Constants of the protective separation distance (ISO/TS 15066 clause 5.5.4).

    Attributes:
        reaction_time_s: T_r [s], sensing + planning + control latency until a stop begins.
        stopping_time_s: T_s [s], worst-case time the robot needs to stop.
        max_stopping_distance_m: upper bound [m] on the robot's stopping distance S_s.
        intrusion_m: C [m] of ISO 13855 (0 for whole-body tracking with shape models).
        sensor_uncertainty_m: Z_d [m], position uncertainty of the sensed person.
        robot_uncertainty_m: Z_r [m], position uncertainty of the robot.
        default_human_speed_mps: v_h [m/s] used when a person's velocity is not measured.
        min_distance_m: floor [m] of S_p (the paper's fixed safety distance).
    """

    reaction_time_s: float
    stopping_time_s: float
    max_stopping_distance_m: float
    intrusion_m: float
    sensor_uncertainty_m: float
    robot_uncertainty_m: float
    default_human_speed_mps: float = ISO_13855_HUMAN_SPEED_MPS
    min_distance_m: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                v = float(value)
            except (TypeError, ValueError) as exc:
                raise InvalidInput(f"{f.name} must be a number >= 0, got {value!r}") from exc
            if not np.isfinite(v) or v < 0.0:
                raise InvalidInput(f"{f.name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, f.name, v)
        if self.default_human_speed_mps <= 0.0:
            raise InvalidInput(
                f"default_human_speed_mps must be > 0 (ISO 13855: 1.6 m/s), got {self.default_human_speed_mps}"
            )

    @property
    def constant_m(self) -> float:
        """The speed-independent part C + Z_d + Z_r [m]."""
        return self.intrusion_m + self.sensor_uncertainty_m + self.robot_uncertainty_m


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(SeparationParams))


def params_from_robot(robot: RobotModel) -> SeparationParams:
    """:class:`SeparationParams` from the ``safety:`` section of the robot's ``robot.yaml``.

    The section's keys are the field names of :class:`SeparationParams`;
    ``default_human_speed_mps`` and ``min_distance_m`` may be left out.

    Raises:
        RobotModelError: the section is missing, not a mapping, has unknown keys or misses
            a required one, or holds a value that is not a finite number >= 0.
    """
    section = robot.settings.get("safety")
    where = f"robot {robot.name!r}: robot.yaml"
    if not isinstance(section, dict):
        raise RobotModelError(
            f"{where} needs a 'safety:' mapping with the keys {', '.join(PARAM_NAMES)}; got {section!r}"
        )
    unknown = sorted(set(section) - set(PARAM_NAMES))
    if unknown:
        raise RobotModelError(f"{where}: unknown safety keys {unknown}; allowed: {', '.join(PARAM_NAMES)}")
    try:
        return SeparationParams(**section)
    except TypeError as exc:  # a required key is missing
        raise RobotModelError(
            f"{where}: safety section incomplete ({exc}); keys: {', '.join(PARAM_NAMES)}"
        ) from exc
    except InvalidInput as exc:
        raise RobotModelError(f"{where}: safety section: {exc}") from exc


def protective_distance(params: SeparationParams, v_h_mps: object, v_r_mps: object) -> np.ndarray:
    """Protective separation distance S_p [m] (ISO/TS 15066 eq. 1-5, constant speeds).

    Args:
        params: the constants T_r, T_s, C, Z_d, Z_r and the floor.
        v_h_mps: (M,) approach speeds [m/s] >= 0 of M obstacles towards the robot.
        v_r_mps: robot speed [m/s] >= 0 towards them: one for all, or (M,) (the directed
            speed towards each, :func:`directed_speeds`; an upper bound is conservative).

    Returns:
        (M,) ``max(S_h + S_r + S_s + C + Z_d + Z_r, min_distance_m)`` [m]; non-decreasing in
        both speeds.

    Raises:
        InvalidInput: a speed is negative or not finite, or v_r has neither 1 nor M entries.
    """
    v_h = np.asarray(v_h_mps, dtype=float).reshape(-1)
    v_r = np.asarray(v_r_mps, dtype=float)
    if v_r.size and not (np.all(np.isfinite(v_r)) and v_r.min() >= 0.0):
        raise InvalidInput(f"robot speed v_r must be finite and >= 0 [m/s], got {np.ravel(v_r).tolist()}")
    if v_h.size and not (np.all(np.isfinite(v_h)) and v_h.min() >= 0.0):
        raise InvalidInput(f"approach speeds v_h must be finite and >= 0 [m/s], got {v_h.tolist()}")
    if v_r.size not in (1, v_h.size):
        raise InvalidInput(f"v_r must be one speed or one per obstacle ({v_h.size}), got {v_r.size}")
    return _protective(params, v_h, v_r.reshape(-1) if v_r.ndim else v_r)


def _protective(p: SeparationParams, v_h: np.ndarray, v_r: np.ndarray | float) -> np.ndarray:
    s_h = v_h * (p.reaction_time_s + p.stopping_time_s)
    s_r = np.multiply(v_r, p.reaction_time_s)
    s_s = np.minimum(np.multiply(v_r, p.stopping_time_s / 2.0), p.max_stopping_distance_m)
    return np.maximum(s_h + (s_r + s_s + p.constant_m), p.min_distance_m)


# --- Approach speed of an obstacle -------------------------------------------------------------


_SHELL_KINDS = ("sphere", "capsule")  # kinds whose surface is a radius around the core
_NO_LIMIT = 1e30


def _pack(ob: Obstacle) -> list[float]:
    """One obstacle as 20 numbers: base_R_obstacle (row-major), centre, velocity, the core's
    box half extents, its radial limit, and the shell radius.

    Every core is "clamp to a box, then clamp radially about the local z axis": a sphere's is
    the box 0 (its centre), a capsule's the box (0, 0, h) (its axis segment), a box's its
    half size (no radial limit), a cylinder's (inf, inf, h) with radial limit r (the solid
    cylinder). Spheres and capsules add their radius as a shell around the core.
    """
    w, x, y, z = ob.orientation.tolist()
    if ob.kind == "box":
        core = [*(ob.size / 2.0).tolist(), _NO_LIMIT]
    elif ob.kind == "cylinder":
        core = [_NO_LIMIT, _NO_LIMIT, ob.length / 2.0, ob.radius]
    else:
        core = [0.0, 0.0, ob.length / 2.0, _NO_LIMIT]
    return [
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
        *ob.position.tolist(),
        *ob.velocity.tolist(),
        *core,
        ob.radius if ob.kind in _SHELL_KINDS else 0.0,
    ]


def _core_gap(local: np.ndarray, half: np.ndarray, radial: np.ndarray | None) -> np.ndarray:
    """Vectors (M, 3, P) from each obstacle's core to the points ``local`` (M, 3, P) in its frame.

    ``half`` (M, 3, 1) are the core's box half extents; ``radial`` (M, 1) its radial limits,
    or None when no obstacle is a cylinder. (Component-major layout: numpy's inner loops then
    run over the P points instead of over 3 coordinates, 3-4x faster for these sizes.)
    """
    closest = np.minimum(np.maximum(local, -half), half)
    if radial is not None:
        rho = np.hypot(closest[:, 0], closest[:, 1])  # (M, P)
        closest[:, :2] *= np.minimum(1.0, radial / np.maximum(rho, 1e-30))[:, None]
    return local - closest


def _approach_speeds(
    obstacles: Sequence[Obstacle],
    points: np.ndarray,
    offsets: np.ndarray | float,
    segments: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Approach speed (M,) [m/s] of each obstacle towards the nearest of ``points`` (P, 3) [m].

    Works in each obstacle's frame: the closest point of the obstacle's core (centre, axis
    segment, solid box or solid cylinder) to every robot point, the nearest robot point by
    distance minus ``offsets`` (P,) [m] (the capsule radii, so the nearest robot *surface*
    decides), and the velocity's component along the unit vector u from the obstacle to it.
    A robot point inside the obstacle gets the full speed.

    With ``segments = (a (C, 3), b (C, 3), owner (P,))`` the points are the ``_AXIS_SAMPLES``
    of C robot segments (point ``s C + c`` lies at ``_AXIS_SAMPLES[s]`` along segment
    ``owner[s C + c] = c``), and the speed bounds the rate at which the gap between the
    obstacle's core and the nearest *segment* shrinks, ``u* . v`` with u* the direction of
    their closest pair (the derivative of the distance of two convex sets under translation):

    - f(t), the distance from ``a + t (b - a)`` to the convex core, is convex in t, so a
      minimiser t* lies within one sample spacing of the best sample; one pass over
      ``_BRACKET`` around it leaves ``|t - t*| <= 1/256``: the point p is within
      ``e = |b - a| / 256`` of a closest point p*.
    - Projection onto a convex set is 1-Lipschitz, so the gap vector ``g = p - y(p)`` is
      within ``2e`` of the true one ``g*``, and ``|g/|g| - g*/|g*|| <= 2 |g - g*| / |g|``:
      ``u* . v <= u . v + 4 e |v| / |g|``. That is what is returned (at most ``|v|``): never
      below the true rate, and above it by at most ``8 e |v| / |g|`` (for the 0.43 m upper
      arm at 0.1 m: 13 % of the speed in the worst case, about 1 % typically).
    """
    M = len(obstacles)
    packed = np.array([_pack(ob) for ob in obstacles]).reshape(M, 20)
    Rt = packed[:, :9].reshape(M, 3, 3).transpose(0, 2, 1)  # obstacle_R_base
    centre, vel, shell = packed[:, 9:12, None], packed[:, 12:15], packed[:, 19]
    half = packed[:, 15:18, None]  # (M, 3, 1)
    radial = packed[:, 18, None] if any(ob.kind == "cylinder" for ob in obstacles) else None
    local = Rt @ (points.T[None] - centre)  # (M, 3, P) in each obstacle's frame
    diff = _core_gap(local, half, radial)
    core = np.sqrt(np.einsum("mip,mip->mp", diff, diff))  # (M, P) distance to the core
    k = np.argmin(core - offsets, axis=1)
    rows = np.arange(M)
    if segments is None:
        g, dist, err = diff[rows, :, k], core[rows, k], 0.0
    else:
        seg_a, seg_b, owner = segments
        c = owner[k]
        a = Rt @ (seg_a[c, :, None] - centre)  # (M, 3, 1) the segment in each obstacle's frame
        ab = Rt @ (seg_b[c, :, None] - centre) - a
        spacing = _AXIS_SAMPLES[1] - _AXIS_SAMPLES[0]
        ts = _AXIS_SAMPLES[k // seg_a.shape[0], None] + spacing * _BRACKET  # (M, G)
        ts = np.minimum(np.maximum(ts, 0.0), 1.0)
        d = _core_gap(a + ab * ts[:, None], half, radial)  # (M, 3, G)
        f2 = np.einsum("mig,mig->mg", d, d)
        j = np.argmin(f2, axis=1)
        g, dist = d[rows, :, j], np.sqrt(f2[rows, j])
        err = np.sqrt(np.einsum("mik,mik->m", ab, ab)) * (2.0 * spacing / (_BRACKET.size - 1))
    v_local = (Rt @ vel[:, :, None])[:, :, 0]  # (M, 3) velocity in each obstacle's frame
    speed = np.sqrt(np.einsum("mi,mi->m", vel, vel))
    inside = dist <= shell + 1e-12  # the robot reaches into the obstacle: no direction
    toward = (np.einsum("mi,mi->m", g, v_local) + 4.0 * err * speed) / np.where(inside, 1.0, dist)
    return np.where(inside, speed, np.minimum(np.maximum(toward, 0.0), speed))


def approach_speed(
    obstacle: Obstacle,
    robot_points: object,
    *,
    velocity_known: bool = True,
    default_speed_mps: float = ISO_13855_HUMAN_SPEED_MPS,
) -> float:
    """Speed [m/s] at which ``obstacle`` approaches the nearest of ``robot_points``.

    The component of the obstacle's velocity along the unit vector from its closest surface
    point to the nearest robot point: the rate at which that separation shrinks (the
    directional derivative of the distance field along the velocity). An obstacle moving
    away, or sideways, has approach speed 0; a robot point inside the obstacle gets the full
    speed ``|v|``.

    Args:
        obstacle: the obstacle, velocity in [m/s] in the base frame.
        robot_points: (P, 3) [m] points of the robot in the base frame.
        velocity_known: False when the obstacle's velocity is not measured (e.g. the first
            frame of a track): the ISO 13855 walking speed is returned instead.
        default_speed_mps: that speed [m/s].

    Returns:
        The approach speed, >= 0 [m/s].
    """
    if not velocity_known:
        return float(default_speed_mps)
    P = np.asarray(robot_points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] == 0:
        raise InvalidInput(f"robot_points must have shape (P, 3) with P >= 1, got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InvalidInput("robot_points must be finite (no NaN or inf)")
    return float(_approach_speeds([obstacle], P, 0.0)[0])


# --- Robot speed ------------------------------------------------------------------------------


def _skew_basis() -> np.ndarray:
    """(3, 9): ``(w @ basis).reshape(3, 3)`` is the cross-product matrix [w]_x."""
    basis = np.zeros((3, 3, 3))
    for i in range(3):
        e = np.eye(3)[i]
        basis[i] = [[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]]
    return basis.reshape(3, 9)


_SKEW = _skew_basis()


@dataclass(frozen=True, eq=False)
class _Chain:
    """Per-robot constants of the single-configuration kinematics.

    Joint j's local transform at angle q is ``origin_j @ (cos q * A + sin q * B + C)`` with the
    4x4 pieces of Rodrigues' formula ``A = I - a a^T``, ``B = [a]_x``, ``C = a a^T + e_33``.
    """

    origin: np.ndarray  # (n, 4, 4) frame_j_T_joint_j at zero angle
    rod_cos: np.ndarray  # (n, 4, 4)
    rod_sin: np.ndarray  # (n, 4, 4)
    rod_const: np.ndarray  # (n, 4, 4)
    axis: np.ndarray  # (n, 3, 1) in the joint frame
    cap_frame: np.ndarray  # (K,) chain frame of each capsule
    cap_frame2: np.ndarray  # (2K,) the same for starts, then ends
    cap_ab: np.ndarray  # (2K, 4, 1) homogeneous segment starts, then ends, in their frames
    cap_radius: np.ndarray  # (K,) [m]


@functools.lru_cache(maxsize=8)
def _chain_constants(robot: RobotModel) -> _Chain:
    A = np.asarray(robot.joint_axis, dtype=float)
    n = A.shape[0]
    rod_cos, rod_sin, rod_const = np.zeros((3, n, 4, 4))
    outer = A[:, :, None] * A[:, None, :]
    rod_cos[:, :3, :3] = np.eye(3) - outer
    rod_sin[:, :3, :3] = (A @ _SKEW).reshape(n, 3, 3)
    rod_const[:, :3, :3] = outer
    rod_const[:, 3, 3] = 1.0
    frame = np.asarray(robot.capsule_frame, dtype=np.int64)
    ab = np.concatenate([robot.capsule_a, robot.capsule_b])
    return _Chain(
        origin=np.ascontiguousarray(robot.joint_origin, dtype=float),
        rod_cos=rod_cos,
        rod_sin=rod_sin,
        rod_const=rod_const,
        axis=A[:, :, None],
        cap_frame=frame,
        cap_frame2=np.concatenate([frame, frame]),
        cap_ab=np.concatenate([ab, np.ones((ab.shape[0], 1))], axis=1)[:, :, None],
        cap_radius=np.asarray(robot.capsule_radius, dtype=float),
    )


def _vector(name: str, value: object, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise InvalidInput(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (no NaN or inf)")
    return arr


def _capsule_motion(robot: RobotModel, q: object, dq: object) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule axis end points (2K, 3) [m] (starts, then ends), their velocities (2K, 3)
    [m/s], and the robot speed bound [m/s] (:func:`robot_speed`).

    Velocities: joint j turns at dq_j about the world axis z_j through the point o_j, so a
    point p carried by frame f moves at ``v(p) = sum_{j<f} dq_j z_j x (p - o_j)
    = W_f x p - U_f`` with the prefix sums ``W_f = sum_{j<f} dq_j z_j`` (the frame's angular
    velocity) and ``U_f = sum_{j<f} (dq_j z_j) x o_j``.
    """
    c = _chain_constants(robot)
    n = c.axis.shape[0]
    Q, dQ = _vector("q", q, n), _vector("dq", dq, n)
    cos, sin = np.cos(Q)[:, None, None], np.sin(Q)[:, None, None]
    local = c.origin @ (cos * c.rod_cos + sin * c.rod_sin + c.rod_const)  # (n, 4, 4)
    F = np.empty((n + 1, 4, 4))  # base_T_frame
    F[0] = np.eye(4)
    F[1] = local[0]
    for j in range(1, n):
        np.matmul(F[j], local[j], out=F[j + 1])
    # Joint j's rotation leaves its own axis fixed: z_j = R_{j+1} axis_j, o_j = t_{j+1}.
    w = (F[1:, :3, :3] @ c.axis)[:, :, 0] * dQ[:, None]  # (n, 3) dq_j z_j [rad/s]
    o = F[1:, :3, 3:]  # (n, 3, 1)
    W = np.zeros((n + 1, 3))
    U = np.zeros((n + 1, 3))
    np.cumsum(w, axis=0, out=W[1:])
    np.cumsum(((w @ _SKEW).reshape(n, 3, 3) @ o)[:, :, 0], axis=0, out=U[1:])
    f2 = c.cap_frame2
    P = (F[f2] @ c.cap_ab)[:, :3, 0]  # (2K, 3)
    V = ((W @ _SKEW).reshape(n + 1, 3, 3)[f2] @ P[:, :, None])[:, :, 0] - U[f2]  # (2K, 3) [m/s]
    K = c.cap_radius.size
    end_speed = np.sqrt(np.einsum("ij,ij->i", V, V)).reshape(2, K).max(axis=0)
    omega = np.sqrt(np.einsum("ij,ij->i", W, W))[c.cap_frame]
    return P, V, float(np.max(end_speed + omega * c.cap_radius))


def robot_speed(robot: RobotModel, q: object, dq: object) -> float:
    """Upper bound [m/s] on the speed of every point of the robot's capsule model.

    A rigid link's point velocity ``v(p) = v(a) + w x (p - a)`` is affine in ``p``, so along a
    capsule axis its norm is largest at an end point; a surface point is at most ``r`` from
    the axis and adds at most ``|w| r``. The bound is therefore
    ``max_k max(|v(a_k)|, |v(b_k)|) + |w_k| r_k``, with the end point velocities from the
    link-point Jacobians (exact, not a lever-arm estimate).

    Args:
        robot: the robot model.
        q: (6,) joint angles [rad].
        dq: (6,) joint velocities [rad/s].
    """
    return _capsule_motion(robot, q, dq)[2]


# --- Directed robot speed towards an obstacle ------------------------------------------------

_DIRECTED_PIECES = 32
"""Each capsule axis is cut into this many pieces for :func:`directed_speeds`."""
# Fractions along each axis: the piece ends (even indices) and the midpoints between them.
_DIRECTED_FINE = np.linspace(0.0, 1.0, 2 * _DIRECTED_PIECES + 1)


def _directed_speeds(
    obstacles: Sequence[Obstacle],
    ends: np.ndarray,
    vels: np.ndarray,
    radii: np.ndarray,
    omni: float,
    min_gap_m: float,
) -> np.ndarray:
    """(M,) upper bounds [m/s] on the robot's directed speed towards each obstacle.

    ``ends`` (2K, 3) [m] and ``vels`` (2K, 3) [m/s] are the capsule axis end points and their
    velocities (starts, then ends), ``radii`` (K,) [m] the capsule radii, ``omni`` the
    omnidirectional bound (:func:`robot_speed`). The argument is :func:`directed_speeds`'.
    """
    M, K = len(obstacles), radii.size
    if omni == 0.0:  # at rest
        return np.zeros(M)
    packed = np.array([_pack(ob) for ob in obstacles]).reshape(M, 20)
    Rt = packed[:, :9].reshape(M, 3, 3).transpose(0, 2, 1)  # obstacle_R_base
    centre, shell = packed[:, 9:12, None], packed[:, 19]
    half = packed[:, 15:18, None]
    radial = packed[:, 18, None] if any(ob.kind == "cylinder" for ob in obstacles) else None
    a, b, va, vb = ends[:K], ends[K:], vels[:K], vels[K:]
    s = _DIRECTED_FINE[:, None, None]  # (F, 1, 1)
    F = s.shape[0]
    # The velocity field of a rigid link is affine along its axis: exact at every fraction.
    v = (1.0 - s) * va + s * vb  # (F, K, 3) [m/s] in the base frame
    x = ((1.0 - s) * a + s * b)[::2]  # (N+1, K, 3) the piece ends
    n = x.shape[0]
    local = Rt @ (x.reshape(-1, 3).T[None] - centre)  # (M, 3, (N+1) K)
    g = _core_gap(local, half, radial)  # from the core's closest point to each x
    delta = np.sqrt(np.einsum("mip,mip->mp", g, g)).reshape(M, n, K)  # core distance [m]
    u = -g.reshape(M, 3, n, K) / np.maximum(delta, 1e-300)[:, None]  # towards the core, obstacle frame
    v_local = (Rt @ v.reshape(-1, 3).T[None]).reshape(M, 3, F, K)
    speed = np.sqrt(np.einsum("fki,fki->fk", v, v))  # (F, K)
    # Piece end j covers the axis within half a piece of it: the fine points 2j - 1 .. 2j + 1.
    j = np.arange(n)
    around = [np.maximum(2 * j - 1, 0), 2 * j, np.minimum(2 * j + 1, F - 1)]
    dot = np.max([np.einsum("minK,minK->mnK", v_local[:, :, i], u) for i in around], axis=0)
    top = np.max([speed[i] for i in around], axis=0)[None]  # (1, N+1, K) largest |v| there
    reach = np.linalg.norm(b - a, axis=1) / (2 * _DIRECTED_PIECES)  # (K,) half a piece [m]
    rho = delta - reach  # lower bound on the core distance within half a piece
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(rho > 0.0, dot + top * reach / rho, np.inf)
    bound = np.minimum(bound, top)  # |v . u| <= |v| in any case
    v_dir = bound.reshape(M, -1).max(axis=1)
    # A person within min_gap_m of a capsule (or touching it): no direction to rely on.
    gap = (rho - shell[:, None, None] - radii).reshape(M, -1).min(axis=1)
    v_dir = np.where(gap < min_gap_m, omni, np.minimum(v_dir, omni))
    return np.maximum(v_dir, 0.0)


def directed_speeds(
    robot: RobotModel, q: object, dq: object, obstacles: Iterable[Obstacle], *, min_gap_m: float = 0.0
) -> np.ndarray:
    """Upper bounds [m/s] on the robot's directed speed towards each obstacle (ISO/TS 15066 v_r).

    For an obstacle with convex shape O, the bound is at least
    ``sup_p max(0, v(p) . u(p))`` over every point p of every capsule axis, with ``v(p)`` the
    point's velocity and ``u(p)`` the unit vector from p to its closest point of O. That sup
    bounds the rate at which the distance between any capsule and O can shrink through the
    robot's own motion (the distance from a capsule's surface is its axis distance minus the
    radius, with the same derivative, and the derivative of a minimum distance is that of one
    of its closest points). Between the 33 points taken along each axis:

    - the velocity field of a rigid link is affine along its axis, so ``v`` is exact at the
      piece midpoints too and ``v . u_j`` (u fixed) is largest at an end of the half piece a
      point j covers; ``|v|`` is convex along the axis, also largest at those ends;
    - ``u(x) = -(x - pi(x)) / |x - pi(x)|`` with pi the projection onto O's core (the
      obstacle minus its sphere/capsule radius: the same direction). ``x - pi(x)`` is
      1-Lipschitz (the complement of a projection onto a convex set is nonexpansive) and
      ``z / |z|`` is (1/rho)-Lipschitz where ``|z| >= rho`` (``rho z / |z|`` is the
      projection onto the ball of radius rho). The core distance is 1-Lipschitz, so within
      ``e`` (half a piece) of point j it is at least ``rho = delta_j - e``, and there
      ``|u(x) - u_j| <= e / rho``.

    Hence ``v(x) . u(x) <= max(v . u_j at the half piece's ends) + max |v| e / rho`` over the
    half piece, at most ``max |v|`` there. The result is the largest of these over all points
    and capsules, clipped at 0 from below (moving away does not shrink S_p below its constant
    part) and at the omnidirectional :func:`robot_speed` from above; where an obstacle comes
    within ``min_gap_m`` of a capsule (or rho <= 0: no reliable direction) it is that
    omnidirectional bound. Scaling ``dq`` by ``c >= 0`` scales the result by ``c``.

    Args:
        robot: the robot model.
        q: (6,) joint angles [rad].
        dq: (6,) joint velocities [rad/s].
        obstacles: M obstacles (their velocities do not matter here: the person stands still).
        min_gap_m: [m] below this capsule-obstacle gap the omnidirectional bound is used.

    Returns:
        (M,) directed speeds [m/s], each in ``[0, robot_speed(robot, q, dq)]``.
    """
    obs = list(obstacles)
    ends, vels, omni = _capsule_motion(robot, q, dq)
    if not obs:
        return np.zeros(0)
    radii = np.asarray(robot.capsule_radius, dtype=float)
    return _directed_speeds(obs, ends, vels, radii, omni, float(min_gap_m))


@functools.lru_cache(maxsize=8)
def _sampling(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points along the capsule axes from their end points: (S K, 2K) weights, and each
    point's capsule radius (S K,) [m] and capsule index (S K,)."""
    K = robot.n_capsules
    eye = np.eye(K)
    weights = np.concatenate(
        [np.concatenate([(1.0 - f) * eye, f * eye], axis=1) for f in _AXIS_SAMPLES], axis=0
    )
    radii = np.tile(np.asarray(robot.capsule_radius, dtype=float), _AXIS_SAMPLES.size)
    return weights, radii, np.tile(np.arange(K), _AXIS_SAMPLES.size)


def separation_margins(
    robot: RobotModel,
    q: object,
    dq: object,
    obstacles: Iterable[Obstacle],
    params: SeparationParams,
    *,
    velocity_known: bool | Sequence[bool] = True,
) -> np.ndarray:
    """Protective separation distance S_p [m] required towards each obstacle right now.

    Each obstacle's ``v_r`` is the robot's directed speed towards it at ``(q, dq)``
    (:func:`directed_speeds`; the omnidirectional :func:`robot_speed` where the obstacle is
    within ``C + Z_d + Z_r`` of a capsule). Each obstacle's ``v_h`` is the rate at
    which it closes in on the nearest robot capsule: the nearest capsule is picked from 9
    samples along every axis (by surface distance), the closest point of that capsule's axis
    to the obstacle is bracketed to 1/256 of the axis, and ``v_h`` is the velocity's
    component along the closest pair's direction plus the error that tolerance allows
    (0 when moving away). Where an obstacle's velocity is not known, ``v_h`` is the params'
    default human speed.

    Args:
        robot: the robot model.
        q: (6,) joint angles [rad].
        dq: (6,) joint velocities [rad/s].
        obstacles: M obstacles with velocities [m/s] in the base frame.
        params: the ISO/TS 15066 constants (:func:`params_from_robot`).
        velocity_known: one flag for all obstacles, or (M,) flags
            (:meth:`planner.safety.prediction.VelocityEstimator.known`).

    Returns:
        (M,) S_p [m]: compare with the clearance between the robot and each obstacle.
    """
    obs = list(obstacles)
    try:
        known = np.broadcast_to(np.asarray(velocity_known, dtype=bool), (len(obs),))
    except ValueError as exc:
        raise InvalidInput(
            f"velocity_known must be one bool or one per obstacle ({len(obs)}), got {np.shape(velocity_known)}"
        ) from exc
    ends, vels, omni = _capsule_motion(robot, q, dq)
    if not obs:
        return np.zeros(0)
    v_r = _directed_speeds(
        obs, ends, vels, np.asarray(robot.capsule_radius, dtype=float), omni, params.constant_m
    )
    weights, radii, owner = _sampling(robot)
    pts = weights @ ends
    K = owner.size // _AXIS_SAMPLES.size
    segments = (ends[:K], ends[K:], owner)
    v_h = np.full(len(obs), params.default_human_speed_mps)
    if known.all():
        v_h = _approach_speeds(obs, pts, radii, segments)
    elif known.any():
        idx = np.flatnonzero(known)
        v_h[idx] = _approach_speeds([obs[i] for i in idx], pts, radii, segments)
    return _protective(params, v_h, v_r)
