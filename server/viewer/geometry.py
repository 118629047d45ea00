"""Small frame conversions the service needs for its responses and the viewer."""

from __future__ import annotations

import numpy as np
import viser.transforms as vtf


def wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) ``wxyz`` with w >= 0 of rotation matrices (..., 3, 3)."""
    q = vtf.SO3.from_matrix(np.asarray(R, dtype=np.float64)).wxyz
    return np.where(q[..., :1] < 0, -q, q)


def z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) taking the local z axis onto the unit vector ``axis`` (3,)."""
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, axis), float(np.dot(z, axis))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)
