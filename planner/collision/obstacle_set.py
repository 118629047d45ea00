"""Obstacles packed once for the collision layers, and the validation of their inputs.

:class:`ObstacleSet` validates a list of :class:`planner.obstacles.Obstacle` and packs it into
flat read-only arrays for the compiled layer (a) (:attr:`ObstacleSet.packed`) and, on first
use, one FCL object per obstacle for layer (b) (:attr:`ObstacleSet.fcl_objects`).
:func:`check_safety` validates a safety distance d_s [m].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass

import fcl
import numpy as np

from planner.errors import InvalidInput, InvalidObstacle
from planner.obstacles import MAX_EXTENT_M, Obstacle

KIND_CODE = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3}


def check_safety(safety: object) -> float:
    """Validate a safety distance d_s [m] and return it as a float.

    Raises:
        InvalidInput: d_s is not a finite number >= 0.
    """
    try:
        value = float(safety)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"safety distance must be a number >= 0 [m], got {safety!r}") from exc
    if not math.isfinite(value) or value < 0.0:
        raise InvalidInput(f"safety distance must be a finite number >= 0 [m], got {safety!r}")
    return value


def _validate_obstacle(ob: object) -> Obstacle:
    if not isinstance(ob, Obstacle):
        raise InvalidObstacle(f"expected planner.obstacles.Obstacle, got {type(ob).__name__}")
    if ob.kind not in KIND_CODE:
        raise InvalidObstacle(
            f"obstacle {ob.id!r}: unknown kind {ob.kind!r}; allowed: {', '.join(KIND_CODE)}"
        )
    for name, value in (("position", ob.position), ("orientation", ob.orientation)):
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise InvalidObstacle(f"obstacle {ob.id!r}: {name} must be finite")
    if np.linalg.norm(ob.orientation) < 1e-9:
        raise InvalidObstacle(f"obstacle {ob.id!r}: orientation must be a non-zero quaternion wxyz")
    if ob.kind == "box":
        dims = {f"size[{i}]": float(s) for i, s in enumerate(np.asarray(ob.size, dtype=float).reshape(-1))}
        if len(dims) != 3:
            raise InvalidObstacle(f"obstacle {ob.id!r}: a box needs size [lx, ly, lz] [m]")
    else:
        dims = {"radius": float(ob.radius)}
        if ob.kind in ("cylinder", "capsule"):
            dims["length"] = float(ob.length)
    for name, v in dims.items():
        if not math.isfinite(v) or v <= 0.0 or v > MAX_EXTENT_M:
            raise InvalidObstacle(f"obstacle {ob.id!r}: {name} must be in (0, {MAX_EXTENT_M}] m, got {v!r}")
    return ob


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Obstacles packed once into flat arrays for the compiled layer (read-only).

    Attributes (M obstacles): ``kind`` (M,) int code (box 0, sphere 1, cylinder 2, capsule 3);
    ``center`` (M, 3) [m]; ``rotation`` (M, 3, 3) base_R_obstacle; ``half`` (M, 3) [m] box
    half extents, or (0, 0, length / 2) for cylinders and capsules; ``radius`` (M,) [m];
    ``bound`` (M,) [m] radius of a sphere about ``center`` holding the shape;
    ``seg_a``/``seg_b`` (M, 3) [m] a capsule's axis ends (the centre for other kinds).
    """

    obstacles: tuple[Obstacle, ...]
    kind: np.ndarray
    center: np.ndarray
    rotation: np.ndarray
    half: np.ndarray
    radius: np.ndarray
    bound: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray

    @classmethod
    def from_obstacles(cls, obstacles: ObstacleSet | Iterable[Obstacle] | None) -> ObstacleSet:
        """Validate and pack obstacles; an ObstacleSet is returned unchanged.

        Raises:
            InvalidObstacle: an element is not an Obstacle, or has a non-positive or
                non-finite size, radius or length, or a non-finite pose.
        """
        if isinstance(obstacles, ObstacleSet):
            return obstacles
        if isinstance(obstacles, Obstacle):
            obstacles = [obstacles]
        obs = tuple(_validate_obstacle(o) for o in (obstacles or ()))
        M = len(obs)
        kind = np.array([KIND_CODE[o.kind] for o in obs], dtype=np.int64)
        center = np.array([o.position for o in obs], dtype=float).reshape(M, 3)
        rotation = np.array([o.rotation for o in obs], dtype=float).reshape(M, 3, 3)
        half = np.array([o.half_extents for o in obs], dtype=float).reshape(M, 3)
        radius = np.array([o.radius for o in obs], dtype=float).reshape(M)
        bound = np.array([o.bounding_radius for o in obs], dtype=float).reshape(M)
        axis_z = rotation[:, :, 2] * half[:, 2:3]
        is_cap = (kind == KIND_CODE["capsule"])[:, None]
        seg_a = np.where(is_cap, center - axis_z, center)
        seg_b = np.where(is_cap, center + axis_z, center)
        arrays = [
            np.ascontiguousarray(a) for a in (kind, center, rotation, half, radius, bound, seg_a, seg_b)
        ]
        for a in arrays:
            a.setflags(write=False)
        return cls(obs, *arrays)

    def __len__(self) -> int:
        return len(self.obstacles)

    @functools.cached_property
    def packed(self) -> tuple[np.ndarray, ...]:
        """The arrays handed to the compiled kernels, in their order."""
        return (
            self.kind,
            self.center,
            self.rotation,
            self.half,
            self.radius,
            self.bound,
            self.seg_a,
            self.seg_b,
        )

    @functools.cached_property
    def fcl_objects(self) -> tuple[fcl.CollisionObject, ...]:
        """One FCL object per obstacle (built on first use, never moved afterwards)."""
        out = []
        for o in self.obstacles:
            if o.kind == "box":
                geom = fcl.Box(*(float(s) for s in o.size))
            elif o.kind == "sphere":
                geom = fcl.Sphere(float(o.radius))
            elif o.kind == "cylinder":
                geom = fcl.Cylinder(float(o.radius), float(o.length))
            else:
                geom = fcl.Capsule(float(o.radius), float(o.length))
            out.append(fcl.CollisionObject(geom, fcl.Transform(o.rotation, np.asarray(o.position, float))))
        return tuple(out)
