"""A compiled RRT-Connect in joint space, with shortcutting and exact verification.

Modules: :mod:`~planner.rrt.kernel` (the planner and the shortcutting, one numba function
with the motion check of :mod:`planner.collision.sweep` inlined) and
:mod:`~planner.rrt.planner` (:func:`rrt_connect`: inputs, attempts within a wall-time budget,
the exact verification of every edge with :func:`planner.collision.motion_free`).

Why numba rather than a library: OMPL (the baseline in ``bench compare``) pays a Python
callback per state; no RRT library on the package index takes a compiled collision check
without a callback per state; numba is already a dependency (the A* and the collision layer
use it) and compiles at first use into its on-disk cache, with nothing fetched at build time.
"""

from .planner import RRTOptions, RRTResult, rrt_connect, warm_up

__all__ = ["RRTOptions", "RRTResult", "rrt_connect", "warm_up"]
