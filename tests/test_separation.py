"""ISO/TS 15066 separation distance: hand-worked values, monotonicity, approach speeds checked
against the distance field's gradient, and the robot speed bound against finite differences."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner import kinematics as K
from planner.errors import InvalidInput, RobotModelError
from planner.obstacles import make_obstacle
from planner.robot import load_robot
from planner.safety import separation as S

# T_r = 0.1 s, T_s = 0.6 s, S_s <= 0.75 m, C = 0, Z_d = 0.02 m, Z_r = 0.01 m (the UR5e file's values).
PARAMS = S.SeparationParams(
    reaction_time_s=0.1,
    stopping_time_s=0.6,
    max_stopping_distance_m=0.75,
    intrusion_m=0.0,
    sensor_uncertainty_m=0.02,
    robot_uncertainty_m=0.01,
    min_distance_m=0.02,
)

speeds = st.floats(0.0, 5.0)
joint_vectors = arrays(np.float64, (6,), elements=st.floats(-np.pi, np.pi))
unit_quats = arrays(np.float64, (4,), elements=st.floats(-1.0, 1.0)).filter(lambda q: np.linalg.norm(q) > 0.1)


# --- protective_distance -----------------------------------------------------------------------


def test_protective_distance_equals_the_hand_worked_iso_example() -> None:
    # S_p = v_h (T_r + T_s) + v_r T_r + min(v_r T_s / 2, S_s,max) + C + Z_d + Z_r
    # v_r = 0.5 m/s: S_r = 0.5 * 0.1 = 0.05; S_s = 0.5 * 0.6 / 2 = 0.15; C + Z_d + Z_r = 0.03.
    #   v_h = 1.6 (ISO 13855 walking): S_h = 1.6 * 0.7 = 1.12 -> S_p = 1.12 + 0.05 + 0.15 + 0.03 = 1.35
    #   v_h = 0.5:                     S_h = 0.35         -> S_p = 0.35 + 0.23 = 0.58
    #   v_h = 0:                                          -> S_p = 0.23
    np.testing.assert_allclose(S.protective_distance(PARAMS, [1.6, 0.5, 0.0], 0.5), [1.35, 0.58, 0.23])
    # v_r = 3 m/s: S_r = 0.3; v_r T_s / 2 = 0.9 > 0.75, so S_s = 0.75 (the published worst case).
    #   v_h = 1.6: S_p = 1.12 + 0.3 + 0.75 + 0.03 = 2.20
    np.testing.assert_allclose(S.protective_distance(PARAMS, [1.6], 3.0), [2.20])
    # Both at rest: 0.03 from the uncertainties; a floor of 0.05 m takes over.
    np.testing.assert_allclose(S.protective_distance(PARAMS, [0.0], 0.0), [0.03])
    np.testing.assert_allclose(
        S.protective_distance(replace(PARAMS, min_distance_m=0.05), [0.0], 0.0), [0.05]
    )


@given(speeds, speeds, speeds, speeds)
def test_protective_distance_grows_with_both_speeds(vh1: float, vh2: float, vr1: float, vr2: float) -> None:
    lo_h, hi_h = sorted((vh1, vh2))
    lo_r, hi_r = sorted((vr1, vr2))
    base = S.protective_distance(PARAMS, [lo_h], lo_r)[0]
    assert S.protective_distance(PARAMS, [hi_h], lo_r)[0] >= base
    assert S.protective_distance(PARAMS, [lo_h], hi_r)[0] >= base
    # Above the floor, S_p grows at exactly T_r + T_s per m/s of approach speed.
    np.testing.assert_allclose(
        S.protective_distance(PARAMS, [hi_h], lo_r)[0] - base, (hi_h - lo_h) * 0.7, atol=1e-12
    )


@pytest.mark.parametrize("bad", [[-0.1], [np.nan], [np.inf]])
def test_protective_distance_rejects_bad_speeds(bad: list[float]) -> None:
    with pytest.raises(InvalidInput, match="approach speeds"):
        S.protective_distance(PARAMS, bad, 0.0)
    with pytest.raises(InvalidInput, match="robot speed"):
        S.protective_distance(PARAMS, [0.0], bad[0])


def test_params_reject_negative_or_missing_values() -> None:
    with pytest.raises(InvalidInput, match="reaction_time_s"):
        replace(PARAMS, reaction_time_s=-0.1)
    with pytest.raises(InvalidInput, match="default_human_speed_mps"):
        replace(PARAMS, default_human_speed_mps=0.0)
    with pytest.raises(InvalidInput, match="sensor_uncertainty_m"):
        replace(PARAMS, sensor_uncertainty_m=float("nan"))


@pytest.mark.parametrize("name", ["ur5e", "ur10e"])
def test_params_from_robot_reads_the_safety_section(name: str) -> None:
    robot = load_robot(name)
    p = S.params_from_robot(robot)
    assert p.default_human_speed_mps == 1.6
    assert p.intrusion_m == 0.0
    assert 0.05 <= p.reaction_time_s <= 0.5 and 0.1 <= p.stopping_time_s <= 2.0
    assert p.min_distance_m == 0.02
    assert set(robot.settings["safety"]) == set(S.PARAM_NAMES)  # every constant written down


def test_params_from_robot_names_what_is_wrong(ur5e) -> None:
    with pytest.raises(RobotModelError, match="needs a 'safety:' mapping"):
        S.params_from_robot(replace(ur5e, settings={}))
    section = dict(ur5e.settings["safety"])
    with pytest.raises(RobotModelError, match="unknown safety keys"):
        S.params_from_robot(replace(ur5e, settings={"safety": {**section, "speed": 1.0}}))
    del section["stopping_time_s"]
    with pytest.raises(RobotModelError, match="incomplete"):
        S.params_from_robot(replace(ur5e, settings={"safety": section}))
    with pytest.raises(RobotModelError, match="reaction_time_s"):
        S.params_from_robot(
            replace(ur5e, settings={"safety": {**ur5e.settings["safety"], "reaction_time_s": -1}})
        )


# --- approach_speed ----------------------------------------------------------------------------


def _obstacle(kind: str, quat: np.ndarray, velocity: np.ndarray, position=(0.6, 0.1, 0.4)):
    return make_obstacle(
        "person",
        kind,
        position,
        orientation=quat,
        size=[0.3, 0.2, 0.5] if kind == "box" else None,
        radius=None if kind == "box" else 0.12,
        length=0.4 if kind in ("capsule", "cylinder") else None,
        velocity=velocity,
    )


def _distance_gradient(ob, p: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference gradient of Obstacle.distance at p: the unit vector pointing from
    the obstacle's closest point to p (independent of separation.py's closest points)."""
    e = np.eye(3) * h
    return (ob.distance(p + e) - ob.distance(p - e)) / (2 * h)


@given(
    st.sampled_from(["sphere", "capsule", "cylinder", "box"]),
    unit_quats,
    arrays(np.float64, (3,), elements=st.floats(-2.0, 2.0)),
    arrays(np.float64, (3,), elements=st.floats(-1.0, 1.0)),
)
def test_approach_speed_is_the_rate_the_distance_shrinks(kind, quat, velocity, direction) -> None:
    ob = _obstacle(kind, quat, velocity)
    if np.linalg.norm(direction) < 1e-3:
        direction = np.array([1.0, 0.0, 0.0])
    p = ob.position + direction / np.linalg.norm(direction) * (ob.bounding_radius + 0.05)
    n = _distance_gradient(ob, p)
    got = S.approach_speed(ob, p[None])
    assert got == pytest.approx(max(0.0, float(n @ velocity)), abs=1e-5)
    assert got <= np.linalg.norm(velocity) + 1e-12
    # Moving straight at the point (along the gradient): the full speed; away from it: 0.
    toward, away = replace(ob, velocity=0.8 * n), replace(ob, velocity=-0.8 * n)
    assert S.approach_speed(away, p[None]) == pytest.approx(0.0, abs=1e-5)
    assert S.approach_speed(toward, p[None]) == pytest.approx(0.8, abs=1e-5)


def test_approach_speed_uses_the_nearest_robot_point_and_the_iso_default() -> None:
    ob = make_obstacle("hand", "sphere", [1.0, 0.0, 0.0], radius=0.1, velocity=[-0.5, 0.0, 0.0])
    near, far = np.array([0.5, 0.0, 0.0]), np.array([1.0, 2.0, 0.0])  # approached vs passed by
    assert S.approach_speed(ob, np.stack([near, far])) == pytest.approx(0.5)
    assert S.approach_speed(ob, far[None]) == pytest.approx(0.0)
    away = replace(ob, velocity=np.array([0.5, 0.0, 0.0]))
    assert S.approach_speed(away, near[None]) == 0.0
    assert S.approach_speed(away, near[None], velocity_known=False) == 1.6
    inside = np.array([[1.02, 0.0, 0.0]])  # a robot point inside the obstacle: full speed
    assert S.approach_speed(away, inside) == pytest.approx(0.5)
    with pytest.raises(InvalidInput, match="robot_points"):
        S.approach_speed(ob, np.zeros((0, 3)))


# --- robot_speed -------------------------------------------------------------------------------


def test_fast_kinematics_matches_link_frames(ur5e, rng) -> None:
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        ends, _, _ = S._capsule_motion(ur5e, q, np.zeros(6))
        segs = K.capsule_segments(ur5e, q)[0]  # (K, 2, 3)
        np.testing.assert_allclose(ends, np.concatenate([segs[:, 0], segs[:, 1]]), atol=1e-12)


@given(joint_vectors, arrays(np.float64, (6,), elements=st.floats(-np.pi, np.pi)))
def test_robot_speed_bounds_every_capsule_end_point(q, dq) -> None:
    robot = load_robot("ur5e")
    dt = 1e-6
    a = K.capsule_segments(robot, q)[0]
    b = K.capsule_segments(robot, q + dq * dt)[0]
    fd = np.linalg.norm(b - a, axis=-1) / dt  # (K, 2) end point speeds
    bound = S.robot_speed(robot, q, dq)
    assert fd.max() <= bound * (1 + 1e-5) + 1e-9
    # Tight: the bound exceeds the fastest end point by at most |w| r (surface points).
    assert bound <= fd.max() + np.abs(dq).sum() * robot.capsule_radius.max() + 1e-5


@given(joint_vectors, arrays(np.float64, (6,), elements=st.floats(-np.pi, np.pi)), st.integers(0, 2**31))
def test_robot_speed_bounds_capsule_surface_points(q, dq, seed) -> None:
    robot = load_robot("ur5e")
    rng = np.random.default_rng(seed)
    dt = 1e-6
    # A random surface point of every capsule, fixed in its chain frame.
    a, b = robot.capsule_a, robot.capsule_b
    s = rng.uniform(0, 1, (a.shape[0], 1))
    u = rng.normal(size=a.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    local = a + s * (b - a) + robot.capsule_radius[:, None] * u
    local_h = np.concatenate([local, np.ones((local.shape[0], 1))], axis=1)

    def world(qq):
        F = K.link_frames(robot, qq)[0][robot.capsule_frame]  # (K, 4, 4)
        return np.einsum("kij,kj->ki", F, local_h)[:, :3]

    fd = np.linalg.norm(world(q + dq * dt) - world(q), axis=1) / dt
    assert fd.max() <= S.robot_speed(robot, q, dq) * (1 + 1e-5) + 1e-9


def test_robot_speed_is_zero_at_rest_and_checks_shapes(ur5e) -> None:
    assert S.robot_speed(ur5e, np.zeros(6), np.zeros(6)) == 0.0
    # Only the base turning at 1 rad/s: the fastest point is the farthest from the base axis.
    q = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    segs = K.capsule_segments(ur5e, q)[0]
    reach = np.hypot(segs[..., 0], segs[..., 1])  # distance of each end point from the z axis
    expected = (reach + ur5e.capsule_radius[:, None]).max()
    assert S.robot_speed(ur5e, q, [1.0, 0, 0, 0, 0, 0]) == pytest.approx(expected, rel=1e-9)
    with pytest.raises(InvalidInput, match="dq must have shape"):
        S.robot_speed(ur5e, np.zeros(6), np.zeros(5))
    with pytest.raises(InvalidInput, match="q must be finite"):
        S.robot_speed(ur5e, np.full(6, np.nan), np.zeros(6))


# --- separation_margins ------------------------------------------------------------------------


def test_separation_margins_combine_robot_and_approach_speeds(ur5e) -> None:
    q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    dq = np.array([0.3, -0.2, 0.1, 0.0, 0.2, 0.5])
    # A sphere beside the gripper (level with its capsule, farther from the base), moving
    # straight at it, one moving away, and one whose speed is unknown.
    gripper = K.capsule_segments(ur5e, q)[0, -1].mean(axis=0)  # middle of the gripper's capsule
    out = gripper + np.array([-0.4, 0.0, 0.03])
    toward = make_obstacle("toward", "sphere", out, radius=0.1, velocity=[0.7, 0.0, 0.0])
    away = make_obstacle("away", "sphere", out, radius=0.1, velocity=[-0.7, 0.0, 0.0])
    # v_r is the robot's directed speed towards each (the same position: the same v_r).
    v_r = S.directed_speeds(ur5e, q, dq, [toward, away, away], min_gap_m=PARAMS.constant_m)
    assert np.all(v_r == v_r[0]) and 0.0 < v_r[0] < S.robot_speed(ur5e, q, dq)
    got = S.separation_margins(ur5e, q, dq, [toward, away, away], PARAMS, velocity_known=[True, True, False])
    expected = S.protective_distance(PARAMS, [0.7, 0.0, 1.6], v_r)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert got[1] == pytest.approx(expected[1])  # moving away: exactly v_h = 0
    assert got[0] > got[1] and got[2] > got[0]
    assert S.separation_margins(ur5e, q, dq, [], PARAMS).shape == (0,)
    # At rest, with a still obstacle, only the constants and the floor remain.
    still = replace(toward, velocity=np.zeros(3))
    np.testing.assert_allclose(S.separation_margins(ur5e, q, np.zeros(6), [still], PARAMS), [0.03])
    with pytest.raises(InvalidInput, match="velocity_known"):
        S.separation_margins(ur5e, q, dq, [toward, away], PARAMS, velocity_known=[True, False, True])


def test_separation_margins_take_the_nearest_robot_surface(ur5e) -> None:
    q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])  # tool pointing down
    tool = K.tool_position(ur5e, q)[0]
    # A tray below the tool rising at 0.4 m/s: straight at the gripper, so v_h = 0.4 exactly;
    # the same tray sliding sideways does not approach.
    tray = make_obstacle("tray", "box", tool - [0.0, 0.0, 0.3], size=[0.2, 0.2, 0.05], velocity=[0, 0, 0.4])
    np.testing.assert_allclose(
        S.separation_margins(ur5e, q, np.zeros(6), [tray], PARAMS), S.protective_distance(PARAMS, [0.4], 0.0)
    )
    # Sliding sideways, it does not approach: v_h is 0 up to the bound on the closest pair's
    # direction error, 4 e |v| / gap with e = 0.1 m / 256 (the gripper axis bracketed to
    # 1/256) and a gap of about 0.3 m: v_h <= 0.4 * 4 / 256 * 0.1 / 0.3 = 0.002 m/s.
    sliding = replace(tray, velocity=np.array([0.0, 0.4, 0.0]))
    got = S.separation_margins(ur5e, q, np.zeros(6), [sliding], PARAMS)[0]
    assert PARAMS.constant_m <= got <= PARAMS.constant_m + 0.7 * 0.002


def _axis_gap(ob, a: np.ndarray, b: np.ndarray) -> float:
    """min over the segment ab of Obstacle.distance, to ~1e-7 of |ab| (convex in the
    segment parameter: a dense grid, then a dense grid around its best point)."""
    s = np.linspace(0.0, 1.0, 2001)
    t = s[np.argmin(ob.distance(a + s[:, None] * (b - a)))]
    s = np.clip(t + np.linspace(-1.0, 1.0, 2001) / 2000, 0.0, 1.0)
    return float(ob.distance(a + s[:, None] * (b - a)).min())


@given(
    st.sampled_from(["sphere", "capsule", "cylinder", "box"]),
    unit_quats,
    arrays(np.float64, (3,), elements=st.floats(-1.0, 1.0)),
    arrays(np.float64, (3,), elements=st.floats(-0.8, 0.8)),
    joint_vectors,
)
def test_separation_margins_bound_the_rate_the_nearest_capsule_gap_shrinks(
    kind, quat, velocity, where, q
) -> None:
    robot = load_robot("ur5e")
    ob = _obstacle(kind, quat, velocity, position=where + np.array([0.0, 0.0, 0.4]))
    segs = K.capsule_segments(robot, q)[0]
    # The documented rule: the nearest capsule by surface distance from 9 samples per axis.
    s = np.linspace(0.0, 1.0, 9)[:, None]
    sampled = np.array([ob.distance(a + s * (b - a)).min() for a, b in segs]) - robot.capsule_radius
    c, second = np.argsort(sampled)[:2]
    axis_gap = _axis_gap(ob, *segs[c])
    assume(axis_gap > 0.005 and sampled[second] - sampled[c] > 1e-6)  # outside; no exact tie
    h = 1e-5
    rate = max(0.0, -(_axis_gap(ob.moved(h), *segs[c]) - _axis_gap(ob.moved(-h), *segs[c])) / (2 * h))
    s_p = S.separation_margins(robot, q, np.zeros(6), [ob], PARAMS)[0]
    v_h = (s_p - PARAMS.constant_m) / (PARAMS.reaction_time_s + PARAMS.stopping_time_s)
    speed = float(np.linalg.norm(velocity))
    assert v_h >= rate - 1e-6  # never below the true rate
    assert v_h <= speed + 1e-9
    # ... and above it by at most twice the documented margin 4 e |v| / gap, e = |b - a| / 256
    # (the margin, plus the direction error it covers).
    e = np.linalg.norm(segs[c][1] - segs[c][0]) / 256
    assert v_h <= rate + 8 * e * speed / axis_gap + 1e-6


# --- directed_speeds ---------------------------------------------------------------------------

person_kinds = st.sampled_from(["capsule", "cylinder", "sphere", "box"])
person_at = arrays(np.float64, (3,), elements=st.floats(-0.9, 0.9))
joint_speeds = arrays(np.float64, (6,), elements=st.floats(-np.pi, np.pi))


def _person(kind: str, quat: np.ndarray, where: np.ndarray):
    return _obstacle(kind, quat, np.zeros(3), position=where + np.array([0.0, 0.0, 0.3]))


@given(person_kinds, unit_quats, person_at, joint_vectors, joint_speeds, st.floats(0.0, 0.1))
def test_directed_speed_never_exceeds_the_omnidirectional_bound(kind, quat, where, q, dq, gap) -> None:
    robot = load_robot("ur5e")
    ob = _person(kind, quat, where)
    v_dir = S.directed_speeds(robot, q, dq, [ob, replace(ob, position=-ob.position)], min_gap_m=gap)
    omni = S.robot_speed(robot, q, dq)
    assert np.all(v_dir >= 0.0)
    assert np.all(v_dir <= omni)
    # Positively homogeneous in dq (the speed limit scales the tick's motion by it).
    np.testing.assert_allclose(
        S.directed_speeds(robot, q, 0.5 * dq, [ob], min_gap_m=gap), 0.5 * v_dir[:1], rtol=1e-9, atol=1e-12
    )


def _segment_distance(ob, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K,) min over each segment a_k b_k of Obstacle.distance (convex in the segment
    parameter outside the shape): golden-section search to machine precision."""
    lo, hi = np.zeros(len(a)), np.ones(len(a))
    g = (np.sqrt(5.0) - 1.0) / 2.0
    f = lambda t: ob.distance(a + t[:, None] * (b - a))  # noqa: E731
    for _ in range(80):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        left = f(m1) < f(m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    ts = np.stack([np.zeros(len(a)), np.ones(len(a)), (lo + hi) / 2.0])
    return np.min([f(t) for t in ts], axis=0)


@given(person_kinds, unit_quats, person_at, joint_vectors, joint_speeds)
def test_directed_speed_bounds_the_rate_the_robot_closes_in(kind, quat, where, q, dq) -> None:
    """The person stands still, the robot moves at dq: by central differences of the exact
    point distances (Obstacle.distance, not separation.py's geometry), no point of any capsule
    axis, no capsule and so not the robot-person distance shrinks faster than v_r,dir."""
    robot = load_robot("ur5e")
    ob = _person(kind, quat, where)
    h = 1e-6
    before, after = (K.capsule_segments(robot, q + sign * h * dq)[0] for sign in (-1.0, 1.0))
    s = np.linspace(0.0, 1.0, 1001)[:, None, None]  # dense fractions along every axis
    x0, x1 = (seg[:, 0] + s * (seg[:, 1] - seg[:, 0]) for seg in (before, after))
    d0, d1 = ob.distance(x0.reshape(-1, 3)), ob.distance(x1.reshape(-1, 3))
    assume(min(d0.min(), d1.min()) > 1e-3)  # every axis point outside the person
    v_dir = S.directed_speeds(robot, q, dq, [ob])[0]
    tol = 1e-6 * (1.0 + np.abs(dq).sum())
    assert float(np.max(d0 - d1)) / (2 * h) <= v_dir + tol  # every sampled axis point
    c0, c1 = (_segment_distance(ob, seg[:, 0], seg[:, 1]) - robot.capsule_radius for seg in (before, after))
    assert float(np.max(c0 - c1)) / (2 * h) <= v_dir + tol  # every capsule
    assert (c0.min() - c1.min()) / (2 * h) <= v_dir + tol  # the robot-person distance


def test_directed_speed_bounds_the_points_between_samples() -> None:
    """A 0.4 m capsule translating at 1 m/s in +y, a small sphere straight ahead of a point
    halfway between two of the points the bound evaluates, and close, so that the direction
    turns fast along the axis: that point approaches at the full 1 m/s, the evaluated points
    more slowly (cos of 5.7 deg), and the bound must still reach 1 m/s."""
    ends = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])  # the axis start, then its end
    vels = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])  # a translation: affine along the axis
    f = (S._DIRECTED_PIECES // 2 + 0.5) / S._DIRECTED_PIECES
    ball = make_obstacle("hand", "sphere", [0.4 * f, 0.07, 0.0], radius=0.01)
    v_dir = S._directed_speeds([ball], ends, vels, np.array([0.02]), 1.0, 0.0)[0]
    assert 1.0 - 1e-12 <= v_dir <= 1.0
    # Behind the capsule: moving away, 0 (clipped: S_p keeps its constant part); beside its
    # end in the direction of the axis: passing, almost nothing.
    behind = replace(ball, position=np.array([0.4 * f, -0.07, 0.0]))
    beyond = replace(ball, position=np.array([0.6, 0.0, 0.0]))
    got = S._directed_speeds([behind, beyond], ends, vels, np.array([0.02]), 1.0, 0.0)
    assert got[0] == 0.0 and 0.0 <= got[1] <= 0.05


def test_directed_speed_is_small_moving_away_or_past_and_full_moving_at(ur5e) -> None:
    """The arm stretched out along -x, only the shoulder lift turning: every point turns about
    the shoulder axis. A person straight ahead of the fastest point gets (at least) that
    point's speed; one straight behind it, or on the shoulder axis beside the arm (which every
    point passes tangentially), gets almost nothing."""
    q, dq = np.zeros(6), np.array([0.0, -0.8, 0.0, 0.0, 0.0, 0.0])
    ends, vels, omni = S._capsule_motion(ur5e, q, dq)
    i = int(np.argmax(np.linalg.norm(vels, axis=1)))
    x, v = ends[i], vels[i]
    speed = float(np.linalg.norm(v))
    frame = K.link_frames(ur5e, q)[0, 2]  # the frame joint 1 turns, its axis through its origin
    axis = frame[:3, :3] @ ur5e.joint_axis[1]
    side = axis if axis @ (ends.mean(axis=0) - frame[:3, 3]) < 0 else -axis  # away from the arm
    beside = frame[:3, 3] + 0.5 * side
    assert abs(axis[1]) == pytest.approx(1.0)  # the shoulder axis is the y axis here
    along_y = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])  # wxyz: z turned onto y
    for kind in ("sphere", "capsule", "cylinder"):
        length = None if kind == "sphere" else 0.3  # axis (capsule, cylinder) along y: the shoulder axis
        toward, away, past = (
            make_obstacle("p", kind, c, orientation=along_y, radius=0.1, length=length)
            for c in (x + 0.3 * v / speed, x - 0.3 * v / speed, beside)
        )
        got = S.directed_speeds(ur5e, q, dq, [toward, away, past])
        assert speed * (1 - 1e-12) <= got[0] <= omni
        assert got[1] <= 0.05 * speed and got[2] <= 0.05 * speed, got
    # Within min_gap_m of a capsule there is no direction to rely on: the omnidirectional bound.
    behind = make_obstacle("p", "sphere", x - 0.3 * v / speed, radius=0.1)
    assert S.directed_speeds(ur5e, q, dq, [behind], min_gap_m=0.5)[0] == pytest.approx(omni)
    assert S.directed_speeds(ur5e, q, dq, [behind])[0] < 0.05 * speed
    assert S.directed_speeds(ur5e, q, np.zeros(6), [behind])[0] == 0.0
