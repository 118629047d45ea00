"""Obstacles as convex cores in their own frames, for the speed computations of the separation.

Every core is "clamp to a box, then clamp radially about the local z axis": a sphere's is the
box 0 (its centre), a capsule's the box (0, 0, h) (its axis segment), a box's its half size (no
radial limit), a cylinder's (inf, inf, h) with radial limit r (the solid cylinder). Spheres and
capsules add their radius as a shell around the core, so the direction from a point to the
core's closest point is the direction to the obstacle's surface.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.obstacles import Obstacle

_SHELL_KINDS = ("sphere", "capsule")  # kinds whose surface is a radius around the core
_NO_LIMIT = 1e30


def _pack(ob: Obstacle) -> list[float]:
    """One obstacle as 20 numbers: base_R_obstacle (row-major), centre, velocity, the core's
    box half extents, its radial limit, and the shell radius."""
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


@dataclass(frozen=True, eq=False)
class ObstacleCores:
    """M obstacles packed as cores (read-only views of one packed (M, 20) array).

    Attributes:
        obstacle_R_base: (M, 3, 3) rotations from the base frame into each obstacle's frame.
        centre: (M, 3, 1) [m] centres in the base frame.
        velocity: (M, 3) [m/s] velocities in the base frame.
        half_extent: (M, 3, 1) [m] the core's box half extents.
        radial_limit: (M, 1) [m] the core's radial limits, or None when no obstacle is a cylinder.
        shell_radius: (M,) [m] the radius around the core (0 for boxes and cylinders).
    """

    obstacle_R_base: np.ndarray
    centre: np.ndarray
    velocity: np.ndarray
    half_extent: np.ndarray
    radial_limit: np.ndarray | None
    shell_radius: np.ndarray

    def gap(self, local: np.ndarray) -> np.ndarray:
        """Vectors (M, 3, P) from each core's closest point to the points ``local`` (M, 3, P).

        ``local`` is given in each obstacle's frame, component-major (numpy's inner loops then
        run over the P points instead of over 3 coordinates).
        """
        half, radial = self.half_extent, self.radial_limit
        closest = np.minimum(np.maximum(local, -half), half)
        if radial is not None:
            rho = np.hypot(closest[:, 0], closest[:, 1])  # (M, P)
            closest[:, :2] *= np.minimum(1.0, radial / np.maximum(rho, 1e-30))[:, None]
        return local - closest


def obstacle_cores(obstacles: Sequence[Obstacle]) -> ObstacleCores:
    """Pack M obstacles as :class:`ObstacleCores`."""
    M = len(obstacles)
    packed = np.array([_pack(ob) for ob in obstacles]).reshape(M, 20)
    return ObstacleCores(
        obstacle_R_base=packed[:, :9].reshape(M, 3, 3).transpose(0, 2, 1),
        centre=packed[:, 9:12, None],
        velocity=packed[:, 12:15],
        half_extent=packed[:, 15:18, None],
        radial_limit=packed[:, 18, None] if any(ob.kind == "cylinder" for ob in obstacles) else None,
        shell_radius=packed[:, 19],
    )
