"""The compiled capsule forward kinematics, re-exported from :mod:`planner.kinematics.capsules`.

Kept so that the module path ``planner.collision.fk`` (named in
:data:`planner.omrm.warmup.KERNELS`) still resolves; the code lives in
:mod:`planner.kinematics.capsules`.
"""

from planner.kinematics.capsules import _capsule_segment as _capsule_segment
from planner.kinematics.capsules import _chain as _chain
from planner.kinematics.capsules import _fast_configurations as _fast_configurations
from planner.kinematics.capsules import _fk_kernel as _fk_kernel
from planner.kinematics.capsules import _joint_step as _joint_step
from planner.kinematics.capsules import _joint_step_cs as _joint_step_cs
from planner.kinematics.capsules import _place_segments as _place_segments
from planner.kinematics.capsules import forward, robot_arrays, segments

__all__ = ["forward", "robot_arrays", "segments"]
