"""Forward kinematics of the arm: the numpy reference and its fast variants, in one place.

Modules:

- :mod:`~planner.kinematics.chain`: the batched numpy reference (link frames, tool pose,
  capsule segments, Jacobians) and the validation of joint configurations;
- :mod:`~planner.kinematics.capsules`: the robot's contiguous kernel arrays and the compiled
  (numba) capsule forward kinematics that the collision kernels inline;
- :mod:`~planner.kinematics.motion`: one configuration's capsule end points with their
  velocities under joint velocities, and the bound on every capsule point's speed;
- :mod:`~planner.kinematics.factored`: the factored theta1 = 0 tables the database sweep
  and queries evaluate.

Every fast variant is cross-tested against the reference in tests/test_kinematics.py.
Frames and units: robot base frame, metres, radians; ``q`` is (N, n) [rad] or (n,).
"""

from .chain import (
    as_configurations,
    axis_rotations,
    capsule_segments,
    flange_jacobian,
    jacobian,
    joint_transforms,
    link_frames,
    tool_position,
    tool_transform,
    wrap_to_pi,
)

__all__ = [
    "as_configurations",
    "axis_rotations",
    "capsule_segments",
    "flange_jacobian",
    "jacobian",
    "joint_transforms",
    "link_frames",
    "tool_position",
    "tool_transform",
    "wrap_to_pi",
]
