"""Collision checking of the robot's capsules against obstacles, itself and the mounting plane.

Two layers (section IV of the paper decides collisions with FCL; we add a fast pre-filter):

(a) A batched conservative layer compiled with numba. For N configurations at once it bounds
    the distance between every robot capsule and every obstacle. Sphere and capsule
    obstacles use exact closed forms; boxes and cylinders use golden-section search over the
    link segment of the obstacle's signed distance (convex and 1-Lipschitz in the point, so
    convex and |b - a|-Lipschitz along the segment) and subtract the rigorous remaining error.
    The layer returns bounds ``lb <= true distance <= ub`` per pair and classifies every
    configuration as

    - ``FREE``: every obstacle pair has ``lb >= d_s + TOL_M``, no self-collision, above the
      plane: the true clearance is at least the safety distance. Never a false "free".
    - ``COLLIDING``: some pair has ``ub < d_s - HIT_MARGIN_M`` (an attained point of a link
      segment is that close; ``TOL_M`` instead of ``HIT_MARGIN_M`` for sphere and capsule
      obstacles, whose FCL distance is exact), or an exact self / plane collision.
    - ``AMBIGUOUS``: anything in between; only FCL decides these.

    The margins are asymmetric because FCL's GJK distance for boxes and cylinders (the
    distance of two attained witness points) never underestimates but may overestimate: FCL
    agrees with every FREE verdict (lb <= true <= FCL), and with every COLLIDING verdict while
    its overestimate stays below HIT_MARGIN_M. tests/test_collision.py checks both.

(b) Exact checks with python-fcl for the final decision (the paper's d(M(θ), O^T)):
    :class:`FclChecker` keeps one ``fcl.CollisionObject`` per robot capsule and updates their
    transforms per query; obstacles keep theirs in their :class:`ObstacleSet`.

Collision with safety distance d_s >= 0: a configuration collides when some capsule is
closer than d_s to some obstacle (FCL distance < d_s; FCL reports -1 for overlapping
shapes), when two capsules of ``robot.self_pairs`` overlap, or when a capsule of
``robot.plane_checked`` reaches below ``robot.mounting_plane_z``.

Obstacles per control tick: pack them once, ``ob = ObstacleSet.from_obstacles(obstacles)``,
and pass ``ob`` to every call of the tick (:func:`motion_free`, :func:`free_config`,
:meth:`FclChecker.is_free`, :func:`planner.omrm.reconfigure`, ...). Every function also
accepts a plain list, but then validates and packs it on every call and builds its FCL
objects again (an ObstacleSet builds them once, on first use). :func:`free_config` gives
``is_free``'s verdict with layer (a) first and calls FCL only where layer (a) is undecided.

Modules, in data-flow order (each imports only from those above it; this package re-exports
the names the rest of the planner uses):

- :mod:`~planner.collision.obstacle_set`: :class:`ObstacleSet`, obstacle validation,
  :func:`check_safety`;
- :mod:`~planner.collision.bounds`: the compiled kernels of layer (a) (pair bounds, verdicts);
- :mod:`~planner.collision.conservative`: layer (a) on configurations and segments;
- :mod:`~planner.collision.fcl_checker`: layer (b), :class:`FclChecker`, and :func:`free_config`;
- :mod:`~planner.collision.walk`: the compiled walks along a joint-space motion;
- :mod:`~planner.collision.motion`: :func:`motion_free`, :func:`check_motion` and the rest of
  the motion checks;
- :mod:`~planner.collision.fast`: the fast compiled verdicts of configurations
  (:func:`fast_classify`: layer (a)'s verdicts with cheap bounds first, FK inlined, early
  exit; :func:`fast_free`: with FCL for the ambiguous);
- :mod:`~planner.collision.sweep`: the fast compiled check of straight motions, in bisection
  order with clearance skipping (:func:`fast_motions`, :func:`fast_motion_free`), the one the
  compiled RRT-Connect (:mod:`planner.rrt`) inlines.

Frames and units: base frame, metres, radians. ``q`` is (N, 6) [rad] (or (6,)); segments are
(N, K, 2, 3) [m], the axis end points of the K capsules as in
:func:`planner.kinematics.capsule_segments`.
"""

from planner.kinematics.capsules import _capsule_segment as _capsule_segment
from planner.kinematics.capsules import _chain as _chain
from planner.kinematics.capsules import _joint_step as _joint_step
from planner.kinematics.capsules import _joint_step_cs as _joint_step_cs
from planner.kinematics.capsules import forward, robot_arrays, segments

from .bounds import (
    AMBIGUOUS,
    COLLIDING,
    FREE,
    GOLDEN_ITERS,
    HIT_MARGIN_M,
    TOL_M,
)
from .bounds import _classify_hinted as _classify_hinted
from .bounds import _pair_bounds as _pair_bounds
from .bounds import _pair_collides as _pair_collides
from .conservative import (
    classify,
    classify_config,
    classify_segments,
    clearance_state,
    conservative_free,
    min_clearance,
    pairs_open,
    plane_collision,
    self_collision,
)
from .fast import PARALLEL_MIN, fast_classify, fast_free
from .fcl_checker import FclChecker, free_config
from .motion import FCL_SAMPLE_COST, MotionVerdict, check_motion, coarse_collides, motion_free, motion_samples
from .obstacle_set import KIND_CODE, ObstacleSet, check_safety
from .sweep import fast_motion_free, fast_motions
from .walk import UNFINISHED

__all__ = [
    "AMBIGUOUS",
    "COLLIDING",
    "FCL_SAMPLE_COST",
    "FREE",
    "GOLDEN_ITERS",
    "HIT_MARGIN_M",
    "KIND_CODE",
    "PARALLEL_MIN",
    "TOL_M",
    "UNFINISHED",
    "FclChecker",
    "MotionVerdict",
    "ObstacleSet",
    "check_motion",
    "check_safety",
    "classify",
    "classify_config",
    "classify_segments",
    "clearance_state",
    "coarse_collides",
    "conservative_free",
    "fast_classify",
    "fast_free",
    "fast_motion_free",
    "fast_motions",
    "forward",
    "free_config",
    "min_clearance",
    "motion_free",
    "motion_samples",
    "pairs_open",
    "plane_collision",
    "robot_arrays",
    "segments",
    "self_collision",
]
