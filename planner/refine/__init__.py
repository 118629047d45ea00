"""Refinement of a database candidate onto the exact target position.

The database stores configurations on a joint grid, so a candidate's tool point is up to
zeta (1 cm on the default database) from the target. Two refinements, both compiled:

- :func:`refine_configuration`: plain damped least squares (DLS) on the tool position
  (Levenberg-Marquardt steps dq = J^T (J J^T + lambda^2 I)^-1 e on joints 1-5; theta6 does
  not move the tool point and is kept). It knows nothing about obstacles.
- :func:`refine_clear`: the same position task with clearance constraints. The lowest-RMSE
  free candidate tends to sit on the edge of the free space, so the minimal-norm DLS step
  often pushes a link into the safety distance. A position task uses 3 of the 5 joints, so
  2 are redundant; each step solves the regularised least-squares problem

      min |J dq - e|^2 + sum_{c in A} (g_c dq - r_c)^2 + lambda^2 |dq|^2

  where A is an active set of clearance constraints: every constraint below its goal
  (r_c = goal - value > 0, pushed back out) and every constraint the step would otherwise
  take below its goal (r_c = goal - value <= 0, allowed to come down to the goal), found in
  up to four rounds. With no constraint in A this is the plain DLS step; with one or two
  it moves the arm in the null space of the position task as far as needed. g_c is the
  gradient of the constraint w.r.t. the active joints by forward differences
  (``FD_STEP_RAD``) of the conservative layer's own bounds. Constraints: every
  capsule-obstacle pair (layer (a)'s lower bound minus the capsule radius minus d_s; goal
  ``GOAL_M``, 1 mm), every self pair of ``robot.self_pairs`` (capsule distance) and every
  plane-checked capsule (height above the mounting plane), both with goal 1 mm. Only
  constraints within ``ACTIVATION_M`` of their floor are looked at, so a candidate with
  room around it costs what plain DLS costs. A step is taken only if it lowers the merit
  error^2 + sum of squared shortfalls below the goals (else halved, up to four times; the
  active set switching in and out made the plain iteration oscillate), and two steps in a
  row that keep more than ``STALL_RATIO`` of the merit end the loop. The loop stops when
  the error is below ``tol_m`` and every constraint is at or above its floor (layer (a)'s
  lower bound >= d_s, capsules apart, above the plane, joints within limits), and reports
  whether it got there.

  What it cannot do: when a constraint's gradient has no component in the null space of
  the position task, the target is not reachable at the clearance goal in that
  configuration family, and the result stays above ``tol_m`` (OMRM then makes a second
  pass with a smaller clearance goal, or tries the next candidate).
  The transition from the current configuration is not part of the problem; the caller
  checks it afterwards.

  The caller still checks the result (layer (a) and FCL on the pairs it leaves open, and
  the transition): the refinement only proposes.

Units: [m], [rad]; positions in the robot base frame.

Modules: :mod:`~planner.refine.dls` (plain DLS), :mod:`~planner.refine.clear` (with clearance
constraints), :mod:`~planner.refine.nullspace` (|det J| of the flange Jacobian and the smallest
joint change along the self-motion manifold of the position task).
"""

from __future__ import annotations

from .clear import (
    ACTIVATION_M,
    FD_STEP_RAD,
    GOAL_M,
    MAX_JOINT_STEP_RAD,
    MAX_POSITION_STEP_M,
    SELF_PLANE_GOAL_M,
    STALL_RATIO,
    refine_clear,
)
from .clear import _constraint as _constraint
from .clear import _constraints_all as _constraints_all
from .dls import pseudo_inverse_steps, refine_configuration
from .nullspace import flange_det, minimize_joint_change

__all__ = [
    "ACTIVATION_M",
    "FD_STEP_RAD",
    "GOAL_M",
    "MAX_JOINT_STEP_RAD",
    "MAX_POSITION_STEP_M",
    "SELF_PLANE_GOAL_M",
    "STALL_RATIO",
    "flange_det",
    "minimize_joint_change",
    "pseudo_inverse_steps",
    "refine_clear",
    "refine_configuration",
]
