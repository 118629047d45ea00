"""Online manipulator reconfiguration (OMRM), Algorithm 1 of the paper, section IV-B.

Algorithm 1: obtain the obstacles O^T_k; get the candidates Theta+_k for the waypoint x_k
from the database; compute the RMSE of every candidate against the current configuration;
rank them from the smallest RMSE; check them for collision in that order and return the
first free one, theta*_k, or report that no alternative configuration exists.

With refinement and the transition check off, :func:`reconfigure` returns exactly what the
literal algorithm (:func:`reconfigure_literal`) returns: the lowest-RMSE candidate that FCL
finds free, ties broken by database order (tests/test_omrm.py cross-checks both against a
brute-force FCL loop over all candidates). It does it fast:

- RMSE and the first ``batch`` ranks in one compiled pass over all C candidates (C reaches
  ~15,000 on the 4 deg database); the rest of the ranking is bucketed and sorted a bucket at
  a time only when the walk gets there (:mod:`planner.omrm.ranking`);
- the walk down the ranking is one compiled loop (:mod:`planner.omrm.screening`): angles moved
  near the current configuration, FK, and the conservative layer (a) of
  :mod:`planner.collision`, the last colliding pair tried first. Candidates it proves
  colliding (an attained distance 2 mm below d_s for boxes and cylinders, 10 um for
  spheres and capsules, or an exact self/plane collision) are skipped without FCL;
  candidates it proves free (lower bound >= d_s + 10 um on every pair) need no FCL either
  (FCL's distance is never below the true one); FCL decides the rest, asked only about the
  capsule-obstacle pairs layer (a) left open (``fcl_all_pairs=True`` asks FCL about every
  pair of every candidate not proved colliding; same answers, slower). Why not FCL on the
  candidates (a) calls colliding, too: FCL costs 50-80 us per candidate against well
  under 1 us for layer (a), i.e. the literal algorithm's cost, and it cannot change the
  answer: for spheres and capsules FCL is exact, for boxes and cylinders its GJK distance
  overestimates by at most 1.3 mm (measured), below the 2 mm margin.

Angles: theta1 comes from the target azimuth (the database recovers it exactly); every joint
is moved to the 2 pi-equivalent angle nearest the current one that lies within the joint
limits (candidates with no such angle are dropped) before the RMSE; theta6 is kept from the
current configuration (it does not move the tool point). The RMSE is over all six joints.

The current configuration is the robot's configuration when the reconfiguration is asked
for (theta_{k-1}, or theta_k of the paper: the one that would collide at x_k): the RMSE is
measured from it and the transition check moves from it.

Beyond the paper (switchable in :class:`OMRMOptions`, the first two on by default):

a. refinement (:func:`planner.refine.refine_clear`): damped-least-squares steps on the tool
   position bring the database's error (<= zeta) below ``refine_tol_m`` while clearance
   constraints (capsule-obstacle pairs, self pairs, the mounting plane) are kept at or
   pushed back above their floors with the 2 redundant joints of the position task. A
   refined configuration counts when its error is below ``PRECISION_M`` (1 mm), layer (a)
   plus FCL on the open pairs find it free and (with the transition check) its transition
   is free. A refinement that ends clear but above 1 mm (held off the target by its 1 mm
   clearance goal) gets a second pass with a ``CLOSE_GOAL_M`` (0.25 mm) goal. When the
   straight motion to the refined configuration collides but the one to the unrefined
   candidate does not, the transition passes through the candidate and then makes the small
   refinement motion, both legs walked (``via_unrefined``; the answer's ``via``). When a
   candidate cannot be refined so, the next-ranked candidates are tried
   (up to ``refine_lookahead`` more collision-free ones); only when none of them can be
   either, the first such candidate is returned unrefined (``refined=False``, error up to
   zeta) as the last resort. With ``require_refined`` there is no last resort;
b. transition check: the joint-space motion current -> theta*_k is checked with
   :func:`planner.collision.check_motion` (no capsule point moves more than ``max_step_m``
   between checks); a candidate whose transition collides is skipped. Each candidate's
   own (unrefined) transition is first tried at ``coarse_samples`` evenly spread samples,
   middle first, and the candidate is skipped at once when one certainly collides; the
   first collision-free candidate, usually the answer, is refined and walked before that
   check (which then runs only if the refined one fails). When a
   person has come closer than d_s to the current configuration, the transition may not
   come closer than the start already is (moving away is allowed);
c. orientation cone (off by default): only candidates whose tool z axis is within
   ``cone_angle_rad`` of ``cone_axis`` are considered, and a refined configuration must
   stay inside the cone too.

Latency bounds (a query with no answer must leave the caller's fallback planner its time):
after ``max_transitions`` collision-free candidates whose transition collides, or once the
transition walks have spent ``transition_budget`` samples (layer (a) samples, an
FCL-decided sample counting ``planner.collision.FCL_SAMPLE_COST``), or once
``screen_budget`` ranked candidates have been screened, OMRM stops with ``ok=False`` and a
reason naming the bound ("use the fallback planner"), or with the last-resort unrefined
answer if it has one. Measured costs on the 2-core benchmark machine: a screened candidate
~0.5-1 us, a walk sample ~0.3-1 us.

Obstacles: pass an :class:`planner.collision.ObstacleSet` packed once per control tick
(``ObstacleSet.from_obstacles(obstacles)``) to :func:`reconfigure` and to the collision
functions; a plain list is validated and packed (and its FCL objects built) on every call
(about 110 us more per call; see :mod:`planner.collision`).

Units: [m], [rad]; positions in the robot base frame.

Modules: :mod:`~planner.omrm.options` (options, result), :mod:`~planner.omrm.common`
(validation, timings, the start's state), :mod:`~planner.omrm.search` (:func:`reconfigure`),
:mod:`~planner.omrm.literal` (:func:`reconfigure_literal`), :mod:`~planner.omrm.warmup`
(:func:`warm_up`: every kernel loaded before the first query).
"""

from __future__ import annotations

# re-exported: the fallback planner and the tests use them
from planner.omrm.ranking import _adjust_rows, _next_batch, _rmse_kernel, select_next
from planner.refine import refine_configuration

from .common import _as_target as _as_target
from .common import default_checker
from .literal import reconfigure_literal
from .options import PRECISION_M, STAGES, CandidateSource, OMRMOptions, OMRMResult
from .search import reconfigure
from .warmup import KERNELS, warm_up

__all__ = [
    "KERNELS",
    "PRECISION_M",
    "STAGES",
    "CandidateSource",
    "OMRMOptions",
    "OMRMResult",
    "_adjust_rows",
    "_next_batch",
    "_rmse_kernel",
    "default_checker",
    "reconfigure",
    "reconfigure_literal",
    "refine_configuration",
    "select_next",
    "warm_up",
]
