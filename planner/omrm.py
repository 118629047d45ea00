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
  a time only when the walk gets there (:mod:`planner.ranking`);
- the walk down the ranking is one compiled loop (:mod:`planner.screening`): angles moved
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
   is free. When a candidate cannot be refined so, the next-ranked candidates are tried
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
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from planner.collision import (
    FREE,
    UNFINISHED,
    FclChecker,
    ObstacleSet,
    check_motion,
    check_safety,
    clearance_state,
    coarse_collides,
    forward,
    free_config,
)
from planner.errors import InvalidInput, StartInCollision
from planner.obstacles import Obstacle
from planner.ranking import (  # re-exported: the fallback planner and the tests use them
    _adjust_rows,
    _next_batch,
    _rmse_kernel,
    select_next,
)
from planner.refine import refine_clear, refine_configuration
from planner.robot import RobotModel
from planner.screening import Screener

__all__ = [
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
]

STAGES = ("lookup", "rmse", "rank", "collision", "refine", "transition", "total")
PRECISION_M = 1e-3  # [m] a refined answer's tool position error is below this


class CandidateSource(Protocol):
    """What OMRM needs from a configuration database (see planner.database)."""

    @property
    def robot(self) -> RobotModel: ...

    def query(self, position: object) -> Any: ...


def _positive_int_or_none(name: str, value: object, minimum: int) -> None:
    if value is not None and (not isinstance(value, int | np.integer) or value < minimum):
        raise InvalidInput(f"{name} must be None or an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class OMRMOptions:
    """Options of :func:`reconfigure` (all validated on construction).

    Attributes:
        safety_distance: d_s [m] >= 0; a capsule closer than this to an obstacle collides.
        refine: collision-aware refinement of the picked candidate's tool position.
        transition_check: check the joint motion from the current configuration.
        cone_axis: (3,) direction in the base frame, or None for no orientation cone.
        cone_angle_rad: half angle [rad] in [0, pi] of the cone about ``cone_axis``.
        batch: how many ranks the first (fused RMSE) pass selects; the rest of the ranking
            is bucketed when the walk goes past them.
        refine_tol_m: refinement stops below this tool position error [m].
        refine_iters: at most this many refinement steps.
        refine_damping: damping lambda [m] of the least-squares steps.
        refine_lookahead: when a collision-free candidate (with a free transition) cannot
            be refined below 1 mm, at most this many further collision-free candidates are
            tried before it is returned unrefined (``refined=False``).
        max_step_m: largest motion [m] of any capsule point between transition checks.
        verify_start: raise StartInCollision when the current configuration collides.
        max_transitions: give up (ok=False, "use the fallback planner") after this many
            collision-free candidates whose direct transition collides (None: no limit). A
            candidate whose straight joint motion sweeps through the obstacle is usually
            followed by ones that need even larger motions; this bounds the latency.
        transition_budget: give up once the transition walks of one query have spent this
            many samples (layer (a) samples; one decided by FCL counts
            ``planner.collision.FCL_SAMPLE_COST``); None: no limit.
        screen_budget: give up after screening this many ranked candidates (None: all C).
        coarse_samples: evenly spread samples of a candidate's transition checked before
            anything else is done with it (refinement, the full walk): a candidate whose
            transition certainly collides at one of them is skipped at once.
        require_refined: skip candidates that cannot be refined below 1 mm (with a free
            end and transition) instead of ever returning one unrefined.
        fcl_all_pairs: ask FCL about every capsule-obstacle pair of every candidate layer
            (a) does not prove colliding, not only the pairs it left open. Same answers
            (FCL's GJK distance is never below the true one, and a proved pair has
            lb >= d_s + 10 um); slower.
    """

    safety_distance: float = 0.02
    refine: bool = True
    transition_check: bool = True
    cone_axis: tuple[float, float, float] | None = None
    cone_angle_rad: float | None = None
    batch: int = 16
    refine_tol_m: float = 1e-4
    refine_iters: int = 20
    refine_damping: float = 1e-3
    refine_lookahead: int = 4
    max_step_m: float = 0.01
    verify_start: bool = False
    max_transitions: int | None = 16
    transition_budget: int | None = 4000
    screen_budget: int | None = None
    coarse_samples: int = 12
    fcl_all_pairs: bool = False
    require_refined: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "safety_distance", check_safety(self.safety_distance))
        if not isinstance(self.batch, int | np.integer) or self.batch < 1:
            raise InvalidInput(f"batch must be an integer >= 1, got {self.batch!r}")
        if (self.cone_axis is None) != (self.cone_angle_rad is None):
            raise InvalidInput("cone_axis and cone_angle_rad must be given together (or neither)")
        if self.cone_axis is not None:
            axis = np.asarray(self.cone_axis, dtype=float).reshape(-1)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
                raise InvalidInput(f"cone_axis must be a finite non-zero 3-vector, got {self.cone_axis!r}")
            object.__setattr__(self, "cone_axis", tuple(float(v) for v in axis / np.linalg.norm(axis)))
            angle = float(self.cone_angle_rad)  # type: ignore[arg-type]
            if not math.isfinite(angle) or not 0.0 <= angle <= math.pi:
                raise InvalidInput(f"cone_angle_rad must be in [0, pi], got {self.cone_angle_rad!r}")
            object.__setattr__(self, "cone_angle_rad", angle)
        for name in ("refine_tol_m", "refine_damping", "max_step_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise InvalidInput(f"{name} must be a finite number > 0, got {getattr(self, name)!r}")
        _positive_int_or_none("max_transitions", self.max_transitions, 0)
        _positive_int_or_none("transition_budget", self.transition_budget, 1)
        _positive_int_or_none("screen_budget", self.screen_budget, 1)
        if not isinstance(self.coarse_samples, int | np.integer) or self.coarse_samples < 1:
            raise InvalidInput(f"coarse_samples must be an integer >= 1, got {self.coarse_samples!r}")
        if self.require_refined and not self.refine:
            raise InvalidInput("require_refined needs refine=True")
        for name in ("refine_iters", "refine_lookahead"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or v < 0:
                raise InvalidInput(f"{name} must be an integer >= 0, got {v!r}")


_DEFAULT_OPTIONS = OMRMOptions()


@dataclass(frozen=True, eq=False)
class OMRMResult:
    """Outcome of one reconfiguration; ``ok=False`` means no alternative configuration.

    Attributes:
        ok: a configuration was found.
        q: (6,) [rad] the configuration theta*_k, or None.
        joint_change_rmse: RMSE [rad] over the six joints between ``q`` and the current one.
        joint_change_mean_abs: mean absolute joint change [rad].
        position_error: |F(q) - target| [m].
        candidates: C, the number of database candidates for the target.
        checked: how many ranked candidates were screened (the answer included).
        timings_ms: per stage (lookup, rmse, rank, collision, refine, transition, total) [ms].
        reason: why ``ok`` is False (None otherwise).
        rank: 0-based position of the answer in the RMSE ranking, or None.
        refined: the answer is refined (error < ``PRECISION_M``). False with refinement on
            means the last resort: no candidate tried could be refined.
        fcl_checks: configurations FCL was asked about (transition samples included).
        transitions_skipped: FCL-free candidates skipped because their transition collides.
        transition_samples: transition walk work spent (see ``OMRMOptions.transition_budget``).
    """

    ok: bool
    q: np.ndarray | None
    joint_change_rmse: float
    joint_change_mean_abs: float
    position_error: float
    candidates: int
    checked: int
    timings_ms: dict[str, float]
    reason: str | None = None
    rank: int | None = None
    refined: bool = False
    fcl_checks: int = 0
    transitions_skipped: int = 0
    transition_samples: int = 0


# --- validation and scratch -------------------------------------------------------------

_LOCAL = threading.local()


def default_checker(robot: RobotModel) -> FclChecker:
    """A per-thread cached :class:`FclChecker` for ``robot``."""
    cache = getattr(_LOCAL, "checkers", None)
    if cache is None:
        cache = _LOCAL.checkers = {}
    ch = cache.get(id(robot))
    if ch is None or ch.robot is not robot:
        ch = cache[id(robot)] = FclChecker(robot)
    return ch


def _as_joint_vector(q: object, n: int) -> np.ndarray:
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"q_current must be a ({n},) vector of joint angles [rad]; got {q!r}") from exc
    if arr.shape != (n,):
        raise InvalidInput(f"q_current must have shape ({n},) [rad]; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInput(f"q_current must be finite (no NaN or inf); got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def _as_target(x: object) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"target must be a (3,) position [m]; got {x!r}") from exc
    if arr.shape != (3,):
        raise InvalidInput(f"target must have shape (3,) [m]; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInput(f"target must be finite (no NaN or inf); got {arr.tolist()}")
    return np.ascontiguousarray(arr)


# --- the algorithm ------------------------------------------------------------------------


def _timings() -> dict[str, float]:
    return dict.fromkeys(STAGES, 0.0)


def _result(
    ok: bool,
    q: np.ndarray | None,
    q_cur: np.ndarray,
    error: float,
    candidates: int,
    checked: int,
    timings: dict[str, float],
    t0: float,
    **extra: Any,
) -> OMRMResult:
    if q is not None:
        q = np.array(q, dtype=float)
        q.setflags(write=False)
        d = (q - q_cur).tolist()
        rmse = math.hypot(*d) / math.sqrt(len(d))
        mean_abs = sum(map(abs, d)) / len(d)
    else:
        rmse = mean_abs = math.nan
    out = OMRMResult(ok, q, rmse, mean_abs, error, candidates, checked, timings, **extra)
    timings["total"] = (time.perf_counter() - t0) * 1e3  # the result's construction included
    return out


def _prepare(
    db: CandidateSource, q_current: object, target: object, obstacles: object, options: OMRMOptions
) -> tuple[RobotModel, np.ndarray, np.ndarray, ObstacleSet]:
    if not isinstance(options, OMRMOptions):
        raise InvalidInput(f"options must be an OMRMOptions, got {type(options).__name__}")
    robot = db.robot
    q_cur = _as_joint_vector(q_current, robot.n_joints)
    x = _as_target(target)
    ob = ObstacleSet.from_obstacles(obstacles)  # type: ignore[arg-type]
    return robot, q_cur, x, ob


def _verify_start(checker: FclChecker, q_cur: np.ndarray, ob: ObstacleSet, d_s: float) -> None:
    if not checker.is_free(q_cur, ob, d_s):
        d = checker.distance(q_cur, ob)
        raise StartInCollision(
            f"the current configuration collides (FCL distance {d:.4f} m, safety distance {d_s} m, "
            "or a self/plane collision); move it clear before asking for a reconfiguration"
        )


def _transition_safety(
    robot: RobotModel, q_cur: np.ndarray, ob: ObstacleSet, d_s: float
) -> tuple[float, str | None]:
    """Safety distance the transition must keep, or a reason why no transition can be free.

    A transition may not come closer than d_s, or than the start already is when an obstacle
    (a person) came closer than d_s to the current configuration: moving away is allowed,
    moving closer is not. The start's clearance is layer (a)'s lower bound (exact for
    spheres and capsules, within 1e-8 m for boxes and cylinders), less 1 mm. A start in
    contact, below the table or self-colliding has no free transition.
    """
    status, touching, d0 = clearance_state(robot, q_cur, ob, d_s)
    if status == FREE:
        return d_s, None
    if touching:
        return 0.0, "the current configuration collides with itself or the mounting plane"
    if d0 >= d_s:
        return d_s, None
    if d0 <= 1e-3:
        return 0.0, (
            f"the current configuration touches an obstacle (clearance {d0:.4f} m), so no "
            "transition from it is free; use the fallback planner"
        )
    return d0 - 1e-3, None


def reconfigure(
    db: CandidateSource,
    q_current: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    options: OMRMOptions | None = None,
    checker: FclChecker | None = None,
) -> OMRMResult:
    """Pick the collision-free database configuration for ``target`` closest to ``q_current``.

    Args:
        db: the configuration database (``db.robot``, ``db.query``).
        q_current: (6,) [rad] the robot's current configuration.
        target: (3,) [m] the waypoint x_k for the tool point, base frame.
        obstacles: O^T_k, an :class:`ObstacleSet` (fastest: pack once per tick) or
            Obstacles (validated and packed here on every call).
        options: :class:`OMRMOptions` (defaults: d_s = 0.02 m, refinement and transition check on).
        checker: FCL scratch to reuse (a per-thread one by default).

    Returns:
        :class:`OMRMResult`; ``ok=False`` with a ``reason`` when no candidate qualifies or a
        latency bound (``max_transitions``, ``transition_budget``, ``screen_budget``) ends
        the search.

    Raises:
        InvalidInput: bad q_current, target or options. InvalidObstacle: a bad obstacle.
        StartInCollision: only with ``options.verify_start`` and a colliding q_current.
    """
    t0 = time.perf_counter()
    opts = _DEFAULT_OPTIONS if options is None else options
    robot, q_cur, x, ob = _prepare(db, q_current, target, obstacles, opts)
    d_s = opts.safety_distance
    ch = checker if checker is not None else default_checker(robot)
    fcl_before = ch.queries
    if opts.verify_start:
        _verify_start(ch, q_cur, ob, d_s)
    T = _timings()
    perf = time.perf_counter
    C = checked = skipped = unrefinable = work = 0
    fallback: tuple[np.ndarray, float, int] | None = None  # last resort: unrefined, transition free
    after_fallback = 0

    def finish(q: np.ndarray, error: float, rank: int, refined: bool) -> OMRMResult:
        return _result(
            True, q, q_cur, error, C, checked, T, t0, rank=rank, refined=refined,
            fcl_checks=ch.queries - fcl_before, transitions_skipped=skipped, transition_samples=work,
        )  # fmt: skip

    def fail(reason: str) -> OMRMResult:
        if fallback is not None:  # the search ended early, but a last-resort answer exists
            return finish(fallback[0], fallback[1], fallback[2], False)
        return _result(
            False, None, q_cur, math.nan, C, checked, T, t0, reason=reason,
            fcl_checks=ch.queries - fcl_before, transitions_skipped=skipped, transition_samples=work,
        )  # fmt: skip

    t = perf()
    cands = db.query(x)
    T["lookup"] = (perf() - t) * 1e3
    C = len(cands)
    if C == 0:
        return fail(f"no database candidates: {cands.reason}")

    t = perf()
    cone = None
    if opts.cone_axis is not None:
        cone = (np.asarray(opts.cone_axis), math.cos(float(opts.cone_angle_rad)))  # type: ignore[arg-type]
    screen = Screener(robot, cands.index, cands.joints, q_cur, ob, d_s, opts.batch, cone)
    T["rmse"] = (perf() - t) * 1e3

    trans_safety = d_s
    if opts.transition_check:
        t = perf()
        trans_safety, why = _transition_safety(robot, q_cur, ob, d_s)
        T["transition"] += (perf() - t) * 1e3
        if why is not None:
            return fail(why)
    budget = opts.transition_budget or 0
    step = opts.max_step_m

    def walk(q_end: np.ndarray) -> int:
        """Full transition walk q_cur -> q_end within what is left of the budget."""
        nonlocal work
        t = perf()
        v = check_motion(
            robot, q_cur, q_end, ob, trans_safety, step, ch, budget=max(budget - work, 1) if budget else 0
        )
        work += v.samples
        T["transition"] += (perf() - t) * 1e3
        return v.status

    def coarse(q_end: np.ndarray) -> bool:
        """A few evenly spread samples of q_cur -> q_end: True when one certainly collides."""
        nonlocal work
        t = perf()
        hit, used = coarse_collides(robot, q_cur, q_end, ob, trans_safety, opts.coarse_samples)
        work += used
        T["transition"] += (perf() - t) * 1e3
        return hit

    first = True
    budget_reason = (
        f"the transition budget ({budget} walk samples) is spent without a free transition; "
        "use the fallback planner"
    )
    while True:
        t = perf()
        i = screen.next(opts.screen_budget)
        checked = screen.screened
        T["collision"] += (perf() - t) * 1e3
        if i < 0:
            break
        if screen.status != FREE or opts.fcl_all_pairs:
            # FCL decides every candidate layer (a) did not prove colliding or free: self/plane
            # collisions are exact in layer (a), so FCL looks at the obstacles only, and
            # (without ``fcl_all_pairs``) only at the capsule-obstacle pairs (a) left open.
            t = perf()
            free = ch.is_free(
                screen.q, ob, d_s, self_check=False, pairs=None if opts.fcl_all_pairs else screen.undecided[0]
            )
            T["collision"] += (perf() - t) * 1e3
            if not free:
                continue
        q_raw, err_raw, rank = screen.q.copy(), float(cands.error[i]), screen.rank
        if fallback is not None:
            if after_fallback >= opts.refine_lookahead:
                break
            after_fallback += 1
        # The first free candidate is usually the answer: it is refined and walked before its
        # coarse check (which only saves work on candidates that turn out to be skipped).
        coarse_pending = opts.transition_check
        if opts.transition_check:
            if opts.max_transitions is not None and skipped >= opts.max_transitions:
                return fail(
                    f"no alternative configuration with a free direct transition among the first "
                    f"{skipped} collision-free candidates (max_transitions); use the fallback planner"
                )
            if budget and work >= budget:
                return fail(budget_reason)
            if not (opts.refine and first):
                coarse_pending = False
                if coarse(q_raw):  # the candidate's own transition certainly collides: skip it unrefined
                    skipped += 1
                    continue
        first = False
        if opts.refine:
            t = perf()
            q_ref, err_ref, clear, _ = refine_clear(
                robot, q_raw, x, ob, d_s, tol_m=opts.refine_tol_m, iters=opts.refine_iters,
                damping=opts.refine_damping,
            )  # fmt: skip
            ok = (
                clear
                and err_ref < PRECISION_M
                and (cone is None or bool(forward(robot, q_ref)[2][0] @ cone[0] >= cone[1] - 1e-12))
                and free_config(robot, q_ref, ob, d_s, ch, all_pairs=opts.fcl_all_pairs)
            )
            T["refine"] += (perf() - t) * 1e3
            if ok and opts.transition_check:
                status = walk(q_ref)
                if status == UNFINISHED:
                    return fail(budget_reason)
                ok = status == FREE
            if ok:
                return finish(q_ref, err_ref, rank, True)
            if coarse_pending and coarse(q_raw):
                skipped += 1
                continue
            if opts.require_refined:
                unrefinable += 1
                continue
            if fallback is None:  # the first candidate that cannot be refined: keep it in reserve
                if opts.transition_check:
                    status = walk(q_raw)
                    if status == UNFINISHED:
                        return fail(budget_reason)
                    if status != FREE:
                        skipped += 1
                        continue
                fallback = (q_raw, err_raw, rank)
            continue
        if opts.transition_check:
            status = walk(q_raw)
            if status == UNFINISHED:
                return fail(budget_reason)
            if status != FREE:
                skipped += 1
                continue
        return finish(q_raw, err_raw, rank, False)
    if fallback is not None:
        return finish(fallback[0], fallback[1], fallback[2], False)
    if opts.screen_budget is not None and checked >= opts.screen_budget and checked < C:
        return fail(
            f"no alternative configuration among the first {checked} ranked candidates of {C} "
            "(screen_budget); use the fallback planner"
        )
    if unrefinable:
        reason = (
            f"no alternative configuration: {unrefinable} collision-free candidates cannot be refined "
            f"below 1 mm without colliding (require_refined), {skipped} need a colliding transition"
        )
    elif cone is not None and skipped == 0:
        reason = f"none of the {C} candidates is free of collision inside the orientation cone"
    elif skipped:
        reason = (
            f"no alternative configuration: every collision-free candidate of {C} "
            f"({skipped}) needs a transition that collides; use the fallback planner"
        )
    else:
        reason = f"no alternative configuration: all {C} candidates collide"
    return fail(reason)


def reconfigure_literal(
    db: CandidateSource,
    q_current: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    options: OMRMOptions | None = None,
    checker: FclChecker | None = None,
) -> OMRMResult:
    """Algorithm 1 as written: full argsort by RMSE, FCL on each ranked candidate in turn.

    The benchmark's reference. Uses only ``options.safety_distance`` and
    ``options.verify_start``: no conservative layer, no refinement, no transition check,
    no orientation cone. FCL checks obstacles, self-collision and the mounting plane.
    """
    t0 = time.perf_counter()
    opts = OMRMOptions() if options is None else options
    robot, q_cur, x, ob = _prepare(db, q_current, target, obstacles, opts)
    d_s = opts.safety_distance
    ch = checker if checker is not None else default_checker(robot)
    fcl_before = ch.queries
    if opts.verify_start:
        _verify_start(ch, q_cur, ob, d_s)
    T = _timings()
    t = time.perf_counter()
    cands = db.query(x)
    T["lookup"] = (time.perf_counter() - t) * 1e3
    C = len(cands)
    if C == 0:
        return _result(
            False, None, q_cur, math.nan, 0, 0, T, t0, reason=f"no database candidates: {cands.reason}"
        )
    t = time.perf_counter()
    cq = np.ascontiguousarray(cands.q, dtype=np.float64)
    rmse = _rmse_kernel(cq, q_cur, robot.lower, robot.upper)
    T["rmse"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    order = np.argsort(rmse, kind="stable")
    T["rank"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    for pos, i in enumerate(order):
        if not math.isfinite(rmse[i]):
            break
        qi = _adjust_rows(cq, order[pos : pos + 1], q_cur, robot.lower, robot.upper)[0]
        if ch.is_free(qi, ob, d_s):
            T["collision"] = (time.perf_counter() - t) * 1e3
            return _result(
                True,
                qi,
                q_cur,
                float(cands.error[i]),
                C,
                pos + 1,
                T,
                t0,
                rank=pos,
                fcl_checks=ch.queries - fcl_before,
            )
    T["collision"] = (time.perf_counter() - t) * 1e3
    return _result(
        False,
        None,
        q_cur,
        math.nan,
        C,
        C,
        T,
        t0,
        reason=f"no alternative configuration: all {C} candidates collide",
        fcl_checks=ch.queries - fcl_before,
    )
