"""The protective separation distance S_p of ISO/TS 15066 (clause 5.5.4, eq. 1-5) and its constants.

In the constant-speed form used here (every term [m], speeds [m/s], times [s])::

    S_p = S_h + S_r + S_s + C + Z_d + Z_r

- ``S_h = v_h (T_r + T_s)``: the person approaches at ``v_h`` while the system reacts (``T_r``:
  sensing + planning + control latency) and while the robot stops (``T_s``, the worst-case
  stopping time at full speed). Without a measured velocity ``v_h`` is ISO 13855's 1.6 m/s.
- ``S_r = v_r T_r``: the robot keeps moving during the reaction time; ``v_r`` is its directed
  speed towards the person (:func:`planner.safety.directed.directed_speeds`).
- ``S_s = min(v_r T_s / 2, max_stopping_distance_m)``: stopping with constant deceleration,
  never beyond the published worst-case stopping distance.
- ``C``: ISO 13855's intrusion distance, 0 for whole-body tracking with shape models.
- ``Z_d``, ``Z_r``: position uncertainty of the sensed person and of the robot.

The result is floored at ``min_distance_m`` (the paper's fixed safety distance is the case
``v_h = v_r = 0``). Invariant: S_p is non-decreasing in both speeds.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from planner.errors import InvalidInput, RobotModelError
from planner.robot import RobotModel

ISO_13855_HUMAN_SPEED_MPS = 1.6
"""Walking speed [m/s] ISO 13855 assumes for a person whose speed is not measured."""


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
