"""Predicted occupancy contains the swept volume; velocities are recovered from frames."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner.errors import InvalidInput
from planner.obstacles import Obstacle, make_obstacle, quat_to_matrix
from planner.safety.prediction import VelocityEstimator, predict, swept_sphere

unit_quats = arrays(np.float64, (4,), elements=st.floats(-1.0, 1.0)).filter(lambda q: np.linalg.norm(q) > 0.1)
velocities = arrays(np.float64, (3,), elements=st.floats(-2.0, 2.0)).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)
sizes = st.floats(0.02, 0.5)


def _extreme_points(ob: Obstacle, rng: np.random.Generator, n: int = 24) -> np.ndarray:
    """Points (n + corners, 3) [m] of the obstacle at t = 0, mostly on its boundary where
    containment is tightest: box corners, cylinder rims, capsule/sphere surface points."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if ob.kind == "box":
        h = ob.size / 2.0
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        local = np.concatenate([corners, rng.uniform(-1, 1, (n, 3)) * h])
    elif ob.kind == "cylinder":
        phi = rng.uniform(0, 2 * np.pi, n)
        z = rng.choice([-1.0, 1.0], n) * ob.length / 2.0
        local = np.stack([ob.radius * np.cos(phi), ob.radius * np.sin(phi), z], axis=1)
    else:
        half_length = ob.length / 2.0 if ob.kind == "capsule" else 0.0
        axis = np.zeros((n, 3))
        axis[:, 2] = rng.uniform(-half_length, half_length, n)
        axis[: n // 2, 2] = rng.choice([-half_length, half_length], n // 2)  # the rounded ends
        local = axis + ob.radius * u
    return ob.position + local @ ob.rotation.T


def _obstacle(kind: str, quat: np.ndarray, velocity: np.ndarray, a: float, b: float, c: float) -> Obstacle:
    return make_obstacle(
        "arm",
        kind,
        [0.3, -0.2, 0.5],
        orientation=quat,
        size=[a, b, c] if kind == "box" else None,
        radius=None if kind == "box" else a,
        length=b if kind in ("capsule", "cylinder") else None,
        velocity=velocity,
    )


@given(
    st.sampled_from(["sphere", "capsule", "cylinder", "box"]),
    unit_quats,
    velocities,
    sizes,
    sizes,
    sizes,
    st.floats(0.05, 1.0),
    st.sampled_from([None, 0.05, 0.2]),
    st.sampled_from([2, 3, 64]),
    st.integers(0, 2**31),
)
def test_predicted_shapes_contain_the_swept_volume(
    kind, quat, velocity, a, b, c, horizon, step, cap, seed
) -> None:
    ob = _obstacle(kind, quat, velocity, a, b, c)
    predicted = predict([ob], horizon, step, max_copies=cap)
    rng = np.random.default_rng(seed)
    n = max(len(predicted) - 1, 1)
    # Random times, the sample times, and the midpoints between them (the worst case).
    times = np.concatenate([rng.uniform(0, horizon, 8), np.arange(2 * n + 1) * horizon / (2 * n)])
    base = _extreme_points(ob, rng)
    points = np.concatenate([base + ob.velocity * t for t in times])
    inside = np.min([p.distance(points) for p in predicted], axis=0)
    assert inside.max() <= 1e-9, f"{(inside > 1e-9).sum()} swept points outside the prediction"


@given(unit_quats, velocities, sizes, sizes)
def test_copies_are_at_most_a_radius_apart(quat, velocity, a, b) -> None:
    for kind in ("capsule", "cylinder", "box"):
        ob = _obstacle(kind, quat, velocity, a, b, a)
        copies = predict([ob], 0.5, max_copies=10_000)
        assert copies[0].position == pytest.approx(ob.position)
        assert copies[-1].position == pytest.approx(ob.position + 0.5 * ob.velocity)
        gaps = np.linalg.norm(np.diff([c.position for c in copies], axis=0), axis=1)
        limit = a if kind != "box" else min(a, b) / 2.0
        assert gaps.max() <= limit + 1e-12
        # Each copy is grown by half the gap, no more.
        grown = ob.inflated(gaps[0] / 2.0)
        assert copies[1].radius == pytest.approx(grown.radius) and copies[1].size == pytest.approx(grown.size)
        # The default cap keeps the count bounded (with a larger gap and inflation instead).
        assert len(predict([ob], 0.5)) == min(len(copies), 64)


def test_copies_are_named_by_their_time() -> None:
    arm = make_obstacle("arm", "capsule", [0.5, 0, 0.4], radius=0.05, length=0.3, velocity=[0.4, 0, 0])
    copies = predict([arm], horizon_s=0.5)
    # travel 0.2 m, spacing <= 0.05 m: 4 intervals of 0.125 s, copies grown by 0.025 m.
    assert [c.id for c in copies] == ["arm@0", "arm@0.125", "arm@0.25", "arm@0.375", "arm@0.5"]
    assert all(c.radius == pytest.approx(0.075) and c.length == arm.length for c in copies)
    assert [c.id for c in predict([arm], 0.5, step_s=0.25)] == ["arm@0", "arm@0.25", "arm@0.5"]
    thirds = predict([replace(arm, velocity=np.array([0.1, 0, 0]))], 0.5, step_s=0.2)
    assert [c.id for c in thirds] == ["arm@0", "arm@0.167", "arm@0.333", "arm@0.5"]


def test_a_moving_sphere_sweeps_exactly_a_capsule(rng) -> None:
    head = make_obstacle("head", "sphere", [0.4, 0.1, 0.6], radius=0.12, velocity=[0.3, -0.4, 0.0])
    (swept,) = predict([head], horizon_s=0.4)
    assert swept.kind == "capsule" and swept.id == "head" and swept.radius == head.radius
    assert swept.length == pytest.approx(0.2)  # |v| H = 0.5 * 0.4
    end = head.position + head.velocity * 0.4
    assert quat_to_matrix(swept.orientation)[:, 2] @ (end - head.position) == pytest.approx(0.2)
    # Exact: points just inside the swept spheres are inside, points just outside are not.
    t = rng.uniform(0, 0.4, 200)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    centres = head.position + t[:, None] * head.velocity
    assert swept.distance(centres + (head.radius - 1e-6) * u).max() <= 0.0
    far = np.abs(t - 0.2) < 0.15  # away from the end caps, the surface is the cylinder part
    normal = u - (u @ (head.velocity / 0.5))[:, None] * (head.velocity / 0.5)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    assert swept.distance(centres[far] + (head.radius + 1e-6) * normal[far]).min() > 0.0
    # Straight down (the +z -> -z special case of the orientation).
    down = swept_sphere(replace(head, velocity=np.array([0.0, 0.0, -1.0])), 0.3)
    assert quat_to_matrix(down.orientation)[:, 2] == pytest.approx([0.0, 0.0, -1.0])


def test_still_obstacles_are_returned_unchanged() -> None:
    table = make_obstacle("table", "box", [0.5, 0, 0], size=[1, 1, 0.1])
    ball = make_obstacle("ball", "sphere", [0.5, 0, 0.3], radius=0.05, velocity=[0.1, 0, 0])
    out = predict([table, ball], horizon_s=0.5)
    assert out[0] is table and out[1].kind == "capsule"
    assert predict([ball], horizon_s=0.0)[0] is ball


def test_predict_rejects_bad_arguments() -> None:
    ball = make_obstacle("ball", "sphere", [0.5, 0, 0.3], radius=0.05, velocity=[0.1, 0, 0])
    with pytest.raises(InvalidInput, match="horizon_s"):
        predict([ball], horizon_s=-0.1)
    with pytest.raises(InvalidInput, match="step_s"):
        predict([ball], step_s=0.0)
    with pytest.raises(InvalidInput, match="max_copies"):
        predict([ball], max_copies=1)


# --- VelocityEstimator -------------------------------------------------------------------------


def _frame(position, id="hand") -> Obstacle:
    return make_obstacle(id, "sphere", position, radius=0.05)


@given(
    arrays(np.float64, (3,), elements=st.floats(-2.0, 2.0)),
    st.floats(0.001, 0.1),
    st.floats(0.05, 1.0),
)
def test_estimator_recovers_a_constant_velocity(velocity, dt, alpha) -> None:
    est = VelocityEstimator(alpha=alpha)
    p0 = np.array([0.4, 0.1, 0.5])
    first = est.update([_frame(p0)], 10.0)
    assert np.all(first[0].velocity == 0.0) and not est.is_known("hand")
    for i in range(1, 6):
        (out,) = est.update([_frame(p0 + velocity * dt * i)], 10.0 + dt * i)
        np.testing.assert_allclose(out.velocity, velocity, atol=1e-9 / dt)
        assert est.is_known("hand")
        np.testing.assert_array_equal(out.position, p0 + velocity * dt * i)  # the pose is untouched


def test_estimator_smooths_exponentially() -> None:
    est = VelocityEstimator(alpha=0.5)
    est.update([_frame([0, 0, 0])], 0.0)
    est.update([_frame([0.1, 0, 0])], 0.1)  # raw 1 m/s: taken as is
    (out,) = est.update([_frame([0.4, 0, 0])], 0.2)  # raw 3 m/s: 0.5 * 3 + 0.5 * 1
    np.testing.assert_allclose(out.velocity, [2.0, 0, 0])


def test_estimator_forgets_an_id_that_disappears() -> None:
    est = VelocityEstimator(alpha=1.0)
    est.update([_frame([0, 0, 0]), _frame([1, 0, 0], "head")], 0.0)
    est.update([_frame([0.1, 0, 0]), _frame([1, 0, 0], "head")], 0.1)
    assert est.is_known("hand")
    est.update([_frame([1, 0, 0], "head")], 0.2)  # the hand leaves the field of view
    assert not est.is_known("hand")
    # It comes back 1 m away: no 10 m/s jump, velocity unknown until the next frame.
    out = est.update([_frame([1.1, 0, 0]), _frame([1, 0, 0], "head")], 0.3)
    assert np.all(out[0].velocity == 0.0)
    np.testing.assert_array_equal(est.known(out), [False, True])
    out = est.update([_frame([1.15, 0, 0]), _frame([1, 0, 0], "head")], 0.4)
    np.testing.assert_allclose(out[0].velocity, [0.5, 0, 0])


def test_estimator_restarts_when_time_goes_backwards() -> None:
    est = VelocityEstimator(alpha=1.0)
    est.update([_frame([0, 0, 0])], 5.0)
    est.update([_frame([0.1, 0, 0])], 5.1)
    (out,) = est.update([_frame([2.0, 0, 0])], 1.0)  # a restarted feed
    assert np.all(out.velocity == 0.0) and not est.is_known("hand")
    (out,) = est.update([_frame([2.0, 0.2, 0])], 1.1)
    np.testing.assert_allclose(out.velocity, [0, 2.0, 0])
    # A repeated time stamp is a duplicate frame: the estimate stays.
    (out,) = est.update([_frame([2.0, 0.9, 0])], 1.1)
    np.testing.assert_allclose(out.velocity, [0, 2.0, 0])


def test_estimator_keeps_velocities_from_the_feed() -> None:
    est = VelocityEstimator()
    measured = make_obstacle("cart", "box", [0, 0, 0], size=[0.2, 0.2, 0.2], velocity=[0.3, 0, 0])
    assert est.update([measured], 0.0)[0] is measured and est.is_known("cart")
    still = replace(measured, position=np.array([0.0, 0.0, 0.0]))
    assert est.update([still], 0.1)[0] is still  # kept, though the position did not change
    ignore = VelocityEstimator(keep_feed_velocity=False)
    ignore.update([measured], 0.0)
    np.testing.assert_allclose(ignore.update([still], 0.1)[0].velocity, [0, 0, 0])


def test_estimator_rejects_bad_input() -> None:
    with pytest.raises(InvalidInput, match="alpha"):
        VelocityEstimator(alpha=0.0)
    est = VelocityEstimator()
    with pytest.raises(InvalidInput, match="twice"):
        est.update([_frame([0, 0, 0]), _frame([1, 0, 0])], 0.0)
    with pytest.raises(InvalidInput, match="finite"):
        est.update([_frame([0, 0, 0])], float("nan"))


def test_copies_keep_every_other_field_of_the_obstacle() -> None:
    from dataclasses import fields

    box = make_obstacle("crate", "box", [0.5, 0, 0.2], orientation=[0.9, 0.1, 0.3, 0.2], size=[0.3, 0.2, 0.1])
    box = replace(box, velocity=np.array([0.0, 0.5, 0.0]))
    copies = predict([box], 0.5)
    grown = box.inflated((copies[1].position - copies[0].position)[1] / 2.0)
    for copy in copies:
        for f in fields(Obstacle):
            if f.name not in ("id", "position"):
                np.testing.assert_array_equal(getattr(copy, f.name), getattr(grown, f.name), err_msg=f.name)
