"""Speed and separation monitoring: the protective separation distance S_p towards each obstacle.

:func:`separation_margins` gives, for the current configuration and joint velocities, S_p of
ISO/TS 15066 (:mod:`~planner.safety.protective`) per obstacle, with the robot's directed speed
towards it as ``v_r`` (:mod:`~planner.safety.directed`) and the obstacle's approach speed as
``v_h`` (:mod:`~planner.safety.approach`). A tick is safe when the conservative clearance to
each obstacle (``collision.min_clearance``) is at least its S_p.

Assumptions: constant speeds over ``T_r + T_s`` (no accelerations); the directed ``v_r`` holds
to first order in ``w (T_r + T_s)`` (a link point turning at ``w`` leaves its tangent line);
a person does not speed up beyond the measured velocity (``velocity_known=False`` assumes the
ISO 13855 walking speed instead).

This module re-exports the names of the other safety modules that callers import from here.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence

import numpy as np

from planner.errors import InvalidInput
from planner.kinematics.motion import capsule_motion
from planner.obstacles import Obstacle
from planner.robot import RobotModel

from .approach import _AXIS_SAMPLES, _approach_speeds, approach_speed
from .directed import _DIRECTED_PIECES as _DIRECTED_PIECES
from .directed import _directed_speeds, directed_speeds, robot_speed
from .protective import (
    ISO_13855_HUMAN_SPEED_MPS,
    PARAM_NAMES,
    SeparationParams,
    _protective,
    params_from_robot,
    protective_distance,
)

__all__ = [
    "ISO_13855_HUMAN_SPEED_MPS",
    "PARAM_NAMES",
    "SeparationParams",
    "approach_speed",
    "directed_speeds",
    "params_from_robot",
    "protective_distance",
    "robot_speed",
    "separation_margins",
]

_capsule_motion = capsule_motion  # the name the tests inspect the kinematics under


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
    ends, vels, omni = capsule_motion(robot, q, dq)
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
