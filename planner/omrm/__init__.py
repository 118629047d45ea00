"""Online manipulator reconfiguration (OMRM), Algorithm 1 of the paper, section IV-B.

Algorithm 1: obtain the obstacles O^T_k; get the candidates Theta+_k for the waypoint x_k
from the database; compute the RMSE of every candidate against the current configuration;
rank them from the smallest RMSE; check them for collision in that order and return the
first free one, theta*_k, or report that no alternative configuration exists.

Equivalence with the literal algorithm: with refinement and the transition check off,
:func:`reconfigure` returns exactly what :func:`reconfigure_literal` returns, the
lowest-RMSE candidate that FCL finds free, ties broken by database order
(tests/test_omrm.py cross-checks both against a brute-force FCL loop over all candidates).
The search keeps it so:

- ranking (:mod:`planner.omrm.ranking`): RMSE and the first ``batch`` ranks in one compiled
  pass over all C candidates; the rest of the ranking is bucketed and sorted a bucket at a
  time only when the walk gets there, in exactly the order of a stable argsort;
- screen (:mod:`planner.omrm.screening`): one compiled walk down the ranking (angles moved
  near the current configuration, FK, the conservative layer (a) of
  :mod:`planner.collision`, the last colliding pair tried first). Candidates it proves
  colliding (an attained distance 2 mm below d_s for boxes and cylinders, 10 um for
  spheres and capsules, or an exact self/plane collision) are skipped; candidates it proves
  free (lower bound >= d_s + 10 um on every pair) are free for FCL too (FCL's distance is
  never below the true one);
- exact check: FCL decides the rest, asked only about the capsule-obstacle pairs the screen
  left open (``fcl_all_pairs=True`` asks FCL about every pair of every candidate not proved
  colliding: the same answers). The 2 mm margin of a proved collision exceeds FCL's GJK
  overestimate for boxes and cylinders, so a skipped candidate is one FCL also calls colliding.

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
   refined configuration counts when its error is below ``PRECISION_M`` (1 mm), the screen
   plus FCL on the open pairs find it free and (with the transition check) its transition
   is free. A refinement that ends clear but above 1 mm gets a second pass with a
   ``CLOSE_GOAL_M`` (0.25 mm) clearance goal. When the straight motion to the refined
   configuration collides but the one to the unrefined candidate does not, the transition
   passes through the candidate and then makes the small refinement motion, both legs
   walked (``via_unrefined``; the answer's ``via``). When a candidate cannot be refined so,
   up to ``refine_lookahead`` more collision-free candidates are tried; only when none of
   them can be either, the first such candidate is returned unrefined (``refined=False``,
   error up to zeta) as the last resort. With ``require_refined`` there is no last resort;
b. transition check: the joint-space motion current -> theta*_k is checked with
   :func:`planner.collision.check_motion` (no capsule point moves more than ``max_step_m``
   between checks); a candidate whose transition collides is skipped. A candidate's own
   (unrefined) transition is first tried at ``coarse_samples`` evenly spread samples,
   middle first, and the candidate is skipped when one certainly collides; the first
   collision-free candidate is refined and walked before that check (which then runs only
   if the refined one fails). When a person has come closer than d_s to the current
   configuration, the transition may not come closer than the start already is (moving
   away is allowed);
c. orientation cone (off by default): only candidates whose tool z axis is within
   ``cone_angle_rad`` of ``cone_axis`` are considered, and a refined configuration must
   stay inside the cone too.

Latency bounds (:mod:`planner.omrm.budget`): after ``max_transitions`` collision-free
candidates whose transition collides, once the transition walks have spent
``transition_budget`` samples (layer (a) samples, an FCL-decided sample counting
``planner.collision.FCL_SAMPLE_COST``), or once ``screen_budget`` ranked candidates have been
screened, OMRM stops with ``ok=False``, ``failure="budget"`` and a reason naming the bound
("use the fallback planner"), or with the last-resort unrefined answer if it has one.

Failures: :attr:`OMRMResult.failure` is ``"unreachable"`` (no database candidate),
``"none_free"`` (every candidate collides, lies outside the cone or needs a colliding
transition) or ``"budget"``; :meth:`OMRMResult.raise_for_failure` turns it into
:class:`planner.errors.UnreachableTarget` or :class:`planner.errors.NoCollisionFreeCandidate`.

Obstacles: pass an :class:`planner.collision.ObstacleSet` packed once per control tick
(``ObstacleSet.from_obstacles(obstacles)``) to :func:`reconfigure` and to the collision
functions; a plain list is validated and packed (and its FCL objects built) on every call.

Units: [m], [rad]; positions in the robot base frame.

Modules: :mod:`~planner.omrm.options` (options, result), :mod:`~planner.omrm.common`
(validation, timings, the start's state), :mod:`~planner.omrm.budget` (latency bounds),
:mod:`~planner.omrm.search` (:func:`reconfigure`), :mod:`~planner.omrm.candidates`
(:func:`free_candidates`, the fallback planner's goals), :mod:`~planner.omrm.literal`
(:func:`reconfigure_literal`), :mod:`~planner.omrm.warmup` (:func:`warm_up`: every kernel
loaded before the first query).
"""

from __future__ import annotations

from planner.omrm.ranking import select_next
from planner.refine import refine_configuration

from .candidates import FreeCandidates, free_candidates
from .common import default_checker
from .literal import reconfigure_literal
from .options import (
    COMPLETE_BUDGET_MS,
    FAILURES,
    PRECISION_M,
    STAGES,
    CandidateSource,
    OMRMOptions,
    OMRMResult,
)
from .search import reconfigure
from .warmup import KERNELS, warm_up

__all__ = [
    "COMPLETE_BUDGET_MS",
    "FAILURES",
    "KERNELS",
    "PRECISION_M",
    "STAGES",
    "CandidateSource",
    "FreeCandidates",
    "OMRMOptions",
    "OMRMResult",
    "default_checker",
    "free_candidates",
    "reconfigure",
    "reconfigure_literal",
    "refine_configuration",
    "select_next",
    "warm_up",
]
