"""FK and Jacobian cross-checked against independent implementations."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner import kinematics as K
from planner.errors import InvalidInput
from planner.kinematics import capsules, factored, motion

joint_vectors = arrays(np.float64, (6,), elements=st.floats(-2 * np.pi, 2 * np.pi))

# Universal Robots' published DH parameters (standard convention).
UR5E_DH = {
    "d": (0.1625, 0, 0, 0.1333, 0.0997, 0.0996),
    "a": (0, -0.425, -0.3922, 0, 0, 0),
    "alpha": (np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0),
}


def dh_tool(q: np.ndarray, tool: float) -> np.ndarray:
    T = np.eye(4)
    for th, d, a, al in zip(q, UR5E_DH["d"], UR5E_DH["a"], UR5E_DH["alpha"], strict=True):
        ct, st_, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array(
            [
                [ct, -st_ * ca, st_ * sa, a * ct],
                [st_, ct * ca, -ct * sa, a * st_],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
    return (T @ np.array([0, 0, tool, 1.0]))[:3]


@pytest.fixture(scope="module")
def urdf(ur5e):
    return yourdfpy.URDF.load(str(ur5e.urdf_path))


@given(q=joint_vectors)
def test_fk_matches_yourdfpy(ur5e, urdf, q):
    urdf.update_cfg(q)
    frames = K.link_frames(ur5e, q)[0]
    for i, name in enumerate(ur5e.frame_names):
        np.testing.assert_allclose(frames[i], urdf.get_transform(name, "base_link"), atol=1e-9)
    np.testing.assert_allclose(
        K.tool_position(ur5e, q)[0], urdf.get_transform("tcp", "base_link")[:3, 3], atol=1e-9
    )


@given(q=joint_vectors)
def test_fk_matches_published_dh(ur5e, q):
    np.testing.assert_allclose(K.tool_position(ur5e, q)[0], dh_tool(q, ur5e.tool_offset), atol=1e-12)


def test_fk_matches_trac_ik(ur5e, rng):
    trac_ik = pytest.importorskip("trac_ik")
    ik = trac_ik.TracIK(
        "base_link", "tcp", str(ur5e.urdf_path), timeout=0.005, epsilon=1e-5, solver_type="Speed"
    )
    assert ik.dof == 6
    Q = rng.uniform(-2 * np.pi, 2 * np.pi, (200, 6))
    P = K.tool_position(ur5e, Q)
    T = K.tool_transform(ur5e, Q)
    for q, p, t in zip(Q, P, T, strict=True):
        pos, R = ik.fk(np.asarray(q, dtype=np.float64))
        np.testing.assert_allclose(pos, p, atol=1e-6)
        np.testing.assert_allclose(R, t[:3, :3], atol=1e-6)


def test_batched_equals_single(ur5e, rng):
    Q = rng.uniform(-np.pi, np.pi, (50, 6))
    batch = K.tool_position(ur5e, Q)
    single = np.stack([K.tool_position(ur5e, q)[0] for q in Q])
    np.testing.assert_array_equal(batch, single)


@given(q=joint_vectors)
def test_jacobian_matches_finite_differences(ur5e, q):
    h = 1e-6
    J = K.jacobian(ur5e, q)[0]
    E = np.eye(6) * h
    Jn = np.stack(
        [
            (K.tool_position(ur5e, q + E[i])[0] - K.tool_position(ur5e, q - E[i])[0]) / (2 * h)
            for i in range(6)
        ],
        axis=1,
    )
    np.testing.assert_allclose(J, Jn, atol=1e-7)


def test_flange_jacobian_determinant_matches_closed_form(ur5e, rng):
    a2, a3, d5 = -0.425, -0.3922, 0.0997
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        s2, s23 = np.cos(q[1]), np.cos(q[1] + q[2])
        closed = (
            a2 * a3 * np.sin(q[2]) * np.sin(q[4]) * (a2 * s2 + a3 * s23 + d5 * np.sin(q[1] + q[2] + q[3]))
        )
        assert np.linalg.det(K.flange_jacobian(ur5e, q)[0]) == pytest.approx(closed, abs=1e-12)


def test_capsules_follow_their_frames(ur5e, rng):
    q = rng.uniform(-np.pi, np.pi, 6)
    frames = K.link_frames(ur5e, q)[0]
    seg = K.capsule_segments(ur5e, q)[0]
    for k in range(ur5e.n_capsules):
        T = frames[ur5e.capsule_frame[k]]
        np.testing.assert_allclose(seg[k, 0], T[:3, :3] @ ur5e.capsule_a[k] + T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(seg[k, 1], T[:3, :3] @ ur5e.capsule_b[k] + T[:3, 3], atol=1e-12)


@pytest.mark.parametrize(
    "bad, word",
    [(np.zeros(5), "shape"), (np.zeros((2, 7)), "shape"), (np.array([0, 0, np.nan, 0, 0, 0]), "finite")],
)
def test_bad_configurations_are_rejected(ur5e, bad, word):
    with pytest.raises(InvalidInput, match=word):
        K.tool_position(ur5e, bad)


# --- The fast variants against the reference ---------------------------------------------------


def _within_limits(robot, rng, n):
    return rng.uniform(robot.lower, robot.upper, (n, robot.n_joints))


def test_compiled_capsule_fk_matches_the_reference(ur5e, rng):
    Q = _within_limits(ur5e, rng, 500)
    segs, tool, tool_z = capsules.forward(ur5e, Q)
    T = K.tool_transform(ur5e, Q)
    assert np.abs(segs - K.capsule_segments(ur5e, Q)).max() <= 1e-12
    assert np.abs(tool - T[:, :3, 3]).max() <= 1e-12
    assert np.abs(tool_z - T[:, :3, 2]).max() <= 1e-12
    np.testing.assert_array_equal(capsules.segments(ur5e, Q), segs)


def test_capsule_motion_matches_the_reference(ur5e, rng):
    """End points against capsule_segments; velocities against the point Jacobians
    ``sum_j dq_j z_j x (p - o_j)`` built from link_frames; the speed bound covers every end."""
    for q, dq in zip(_within_limits(ur5e, rng, 100), rng.uniform(-3.0, 3.0, (100, 6)), strict=True):
        ends, vels, bound = motion.capsule_motion(ur5e, q, dq)
        segs = K.capsule_segments(ur5e, q)[0]  # (K, 2, 3)
        assert np.abs(ends - np.concatenate([segs[:, 0], segs[:, 1]])).max() <= 1e-12
        F = K.link_frames(ur5e, q)[0]
        joint = F[:-1] @ ur5e.joint_origin  # joint j's frame before its rotation
        z = np.einsum("jab,jb->ja", joint[:, :3, :3], ur5e.joint_axis)
        o = joint[:, :3, 3]
        frame = np.concatenate([ur5e.capsule_frame, ur5e.capsule_frame])
        expected = np.stack(
            [
                sum((dq[j] * np.cross(z[j], p - o[j]) for j in range(f)), np.zeros(3))
                for p, f in zip(ends, frame, strict=True)
            ]
        )
        assert np.abs(vels - expected).max() <= 1e-12
        assert bound >= np.linalg.norm(vels, axis=1).max()


def test_factored_tables_match_the_reference(ur5e, rng):
    t = factored.sweep_tables(ur5e, 4.0)
    n, grid = t.n, factored.grid_angles(4.0)
    i23, i45 = rng.integers(n * n, size=300), rng.integers(n * n, size=300)
    q = np.zeros((300, 6))
    q[:, 1], q[:, 2], q[:, 3], q[:, 4] = grid[i23 // n], grid[i23 % n], grid[i45 // n], grid[i45 % n]
    F = K.link_frames(ur5e, q)
    assert t.lower is not None and t.upper is not None
    assert np.abs(t.lower[i23] - F[:, :4]).max() <= 1e-12
    frame3_T = np.linalg.inv(F[:, 3])[:, None] @ F[:, 3:]  # frame3_T_frame_f, f = 3..6
    assert np.abs(t.upper[i45] - frame3_T).max() <= 1e-12
    p = K.tool_position(ur5e, q)
    kernel = np.array([factored._tool_point(t.A, t.b, a, b) for a, b in zip(i23, i45, strict=True)])
    assert np.abs(kernel - p).max() <= 1e-12
