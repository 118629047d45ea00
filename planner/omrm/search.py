"""The fast search of Algorithm 1 as named stages: screen, exact check, refine, transition.

:func:`reconfigure` runs one :class:`_Search`: the screen walks down the RMSE ranking with the
conservative layer (:class:`planner.omrm.screening.Screener`), the exact check asks FCL about
the capsule-obstacle pairs the screen left open, the refinement moves a free candidate onto
the target with clearance, and the transition check walks the joint motion to it. The latency
bounds and their counters live in one :class:`planner.omrm.budget.SearchBudget`. See
:mod:`planner.omrm` for the algorithm and its invariants; :mod:`planner.omrm.literal` is the
literal algorithm it answers like.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

from planner.collision import (
    COLLIDING,
    FREE,
    TOL_M,
    UNFINISHED,
    FclChecker,
    ObstacleSet,
    check_motion,
    coarse_collides,
    forward,
    free_config,
)
from planner.obstacles import Obstacle
from planner.omrm.screening import Screener
from planner.refine import GOAL_M, flange_det, minimize_joint_change, refine_clear

from .budget import BudgetSpent, SearchBudget
from .common import _prepare, _result, _timings, _transition_safety, _verify_start, default_checker
from .options import (
    _DEFAULT_OPTIONS,
    BUDGET,
    CLOSE_GOAL_M,
    NONE_FREE,
    PRECISION_M,
    UNREACHABLE,
    CandidateSource,
    OMRMOptions,
    OMRMResult,
)

NOT_WALKED = -1  # the status of a transition that has not been walked (FREE, COLLIDING are >= 0)


class _Candidate(NamedTuple):
    """A ranked candidate the exact check found free."""

    q: np.ndarray  # (n,) [rad], moved near the current configuration
    error: float  # [m] the database's tool position error
    rank: int  # 0-based position in the RMSE ranking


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
        :class:`OMRMResult`; ``ok=False`` with a ``reason`` and a ``failure`` kind when no
        candidate qualifies or a latency bound (``max_transitions``, ``transition_budget``,
        ``screen_budget``) ends the search.

    Raises:
        InvalidInput: bad q_current, target or options. InvalidObstacle: a bad obstacle.
        StartInCollision: only with ``options.verify_start`` and a colliding q_current.
    """
    return _Search(db, q_current, target, obstacles, options, checker).run()


class _Search:
    """One query of :func:`reconfigure`: its inputs, scratch, counters and stages (not thread-safe).

    Invariant: candidates are considered in the strict ranking order (RMSE, database index);
    ``last_resort`` is the first collision-free candidate with a free unrefined transition
    that could not be refined, and once it is set at most ``refine_lookahead`` more are tried.
    """

    def __init__(
        self,
        db: CandidateSource,
        q_current: object,
        target: object,
        obstacles: ObstacleSet | Iterable[Obstacle] | None,
        options: OMRMOptions | None,
        checker: FclChecker | None,
    ) -> None:
        self.t0 = time.perf_counter()
        self.opts = opts = _DEFAULT_OPTIONS if options is None else options
        self.db = db
        self.robot, self.q_cur, self.target, self.ob = _prepare(db, q_current, target, obstacles, opts)
        self.d_s = opts.safety_distance
        self.checker = checker if checker is not None else default_checker(self.robot)
        self.fcl_before = self.checker.queries
        if opts.verify_start:
            _verify_start(self.checker, self.q_cur, self.ob, self.d_s)
        self.timings = _timings()
        self.budget = SearchBudget.from_options(opts, self.t0)
        self.candidates = 0  # C
        self.checked = 0  # ranked candidates screened
        self.unrefinable = 0  # free candidates skipped by require_refined
        self.free_end = 0  # ranked candidates found free at their end
        self.trans_free = 0  # free candidates whose transition was found free
        self.singular = 0  # configurations dropped for |det J| < robot.singularity_det_min
        self.last_resort: _Candidate | None = None
        self.after_last_resort = 0
        self.first = True  # no candidate has been considered yet
        self.trans_safety = self.d_s  # [m] the clearance a transition keeps
        self.cone: tuple[np.ndarray, float] | None = None  # (unit axis (3,), cos of the half angle)
        self.cands: Any = None
        self.screen: Screener | None = None

    # --- the search -------------------------------------------------------------------------

    def run(self) -> OMRMResult:
        """The answer: the first candidate down the ranking that passes every stage."""
        try:
            stopped = self._start()
            if stopped is not None:
                return stopped
            while (i := self._screen()) >= 0:
                if not self._exact_free():
                    continue
                self.free_end += 1
                self.budget.check_time()
                screen = self.screen
                assert screen is not None
                cand = _Candidate(screen.q.copy(), float(self.cands.error[i]), screen.rank)
                if self.last_resort is not None:
                    if self.after_last_resort >= self.opts.refine_lookahead:
                        break
                    self.after_last_resort += 1
                answer = self._consider(cand)
                if answer is not None:
                    return answer
        except BudgetSpent as stop:
            return self._fail(str(stop) + self._singular_note(), BUDGET)
        return self._exhausted()

    def _start(self) -> OMRMResult | None:
        """Look the target up, rank the candidates, set the transition's clearance; a failure or None."""
        perf, opts = time.perf_counter, self.opts
        t = perf()
        self.cands = cands = self.db.query(self.target)
        self.timings["lookup"] = (perf() - t) * 1e3
        self.candidates = len(cands)
        if self.candidates == 0:
            return self._fail(f"no database candidates: {cands.reason}", UNREACHABLE)
        t = perf()
        if opts.cone_axis is not None:
            self.cone = (np.asarray(opts.cone_axis), math.cos(float(opts.cone_angle_rad)))  # type: ignore[arg-type]
        self.screen = Screener(
            self.robot, cands.index, cands.joints, self.q_cur, self.ob, self.d_s, opts.batch, self.cone
        )
        self.timings["rmse"] = (perf() - t) * 1e3
        if opts.transition_check:
            t = perf()
            self.trans_safety, why = _transition_safety(self.robot, self.q_cur, self.ob, self.d_s)
            self.timings["transition"] += (perf() - t) * 1e3
            if why is not None:
                return self._fail(why, NONE_FREE)
        return None

    def _consider(self, cand: _Candidate) -> OMRMResult | None:
        """One exactly free candidate through refinement and transition: the answer, or None to go on."""
        opts = self.opts
        # The first free candidate is usually the answer: it is refined and walked before its
        # coarse check (which only saves work on candidates that turn out to be skipped).
        coarse_pending = opts.transition_check
        if opts.transition_check:
            self.budget.check_transitions()
            if not (opts.refine and self.first):
                coarse_pending = False
                if self._coarse(cand.q):  # its own transition certainly collides: skip it unrefined
                    return self._skip()
        self.first = False
        raw_status = NOT_WALKED  # the walk current -> cand.q
        if opts.refine:
            answer, raw_status = self._refined_answer(cand)
            if answer is not None:
                return answer
            if raw_status == COLLIDING:
                return self._skip()
            if coarse_pending and raw_status != FREE and self._coarse(cand.q):
                return self._skip()
            if opts.require_refined:
                self.unrefinable += 1
                return None
            if self.last_resort is not None:
                return None
        return self._unrefined_answer(cand, raw_status)

    def _refined_answer(self, cand: _Candidate) -> tuple[OMRMResult | None, int]:
        """(the refined answer or None, the status of the walk current -> cand.q or NOT_WALKED)."""
        q_ref, err_ref, ok = self._refine(cand.q)
        raw_status = NOT_WALKED
        via = None
        if ok and self.opts.transition_check:
            status = self._walk(q_ref)
            if status == COLLIDING and self.opts.via_unrefined:
                # Through the unrefined candidate (its own motion checked), then the small
                # refinement motion (checked too).
                raw_status = self._walk(cand.q)
                status = self._walk(q_ref, cand.q) if raw_status == FREE else raw_status
                via = cand.q
            ok = status == FREE
            self.trans_free += ok
        if not ok:
            return None, raw_status
        if via is not None:
            via.setflags(write=False)
        return self._finish(q_ref, err_ref, cand.rank, True, via), raw_status

    def _unrefined_answer(self, cand: _Candidate, raw_status: int) -> OMRMResult | None:
        """The unrefined answer (refinement off), or None after keeping it as the last resort."""
        status = FREE
        if self.opts.transition_check:
            status = raw_status if raw_status != NOT_WALKED else self._walk(cand.q)
        if status != FREE:
            return self._skip()
        self.trans_free += self.opts.transition_check
        if not self._regular(cand.q):  # the database prunes these; a guard at the threshold's edge
            return None
        if not self.opts.refine:
            return self._finish(cand.q, cand.error, cand.rank, False)
        self.last_resort = cand
        return None

    def _exhausted(self) -> OMRMResult:
        """The result when the ranking (or the screen budget, or the lookahead) is used up."""
        if self.last_resort is not None:
            return self._finish_last_resort()
        reason = self.budget.screen_stop(self.checked, self.candidates)
        if reason is not None:
            return self._fail(reason, BUDGET)
        return self._fail(self._none_free_reason() + self._singular_note(), NONE_FREE)

    def _singular_note(self) -> str:
        """What the singularity threshold removed, for a reason ("" when nothing)."""
        if not self.singular:
            return ""
        return (
            f"; {self.singular} otherwise usable configurations were dropped below the singularity "
            f"threshold (|det J| < {self.robot.singularity_det_min:g} m^3)"
        )

    def _none_free_reason(self) -> str:
        C, skipped = self.candidates, self.budget.skipped
        if self.unrefinable:
            return (
                f"no alternative configuration: {self.unrefinable} collision-free candidates cannot be "
                f"refined below 1 mm without colliding (require_refined), {skipped} need a colliding transition"
            )
        if self.cone is not None and skipped == 0:
            return f"none of the {C} candidates is free of collision inside the orientation cone"
        if skipped:
            return (
                f"no alternative configuration: every collision-free candidate of {C} "
                f"({skipped}) needs a transition that collides; use the fallback planner"
            )
        return f"no alternative configuration: all {C} candidates collide"

    # --- the stages -------------------------------------------------------------------------

    def _screen(self) -> int:
        """The next candidate the conservative layer does not prove colliding, or -1 (ranking or budget used up)."""
        assert self.screen is not None
        t = time.perf_counter()
        i = self.screen.next(self.budget.screen_candidates)
        self.checked = self.screen.screened
        self.timings["collision"] += (time.perf_counter() - t) * 1e3
        return i

    def _exact_free(self) -> bool:
        """FCL's verdict on the screened candidate, unless the screen proved it free.

        Self and plane collisions are exact in the screen, so FCL looks at the obstacles only,
        and (without ``fcl_all_pairs``) only at the capsule-obstacle pairs the screen left open.
        """
        screen, all_pairs = self.screen, self.opts.fcl_all_pairs
        assert screen is not None
        if screen.status == FREE and not all_pairs:
            return True
        t = time.perf_counter()
        pairs = None if all_pairs else screen.undecided[0]
        free = self.checker.is_free(screen.q, self.ob, self.d_s, self_check=False, pairs=pairs)
        self.timings["collision"] += (time.perf_counter() - t) * 1e3
        return bool(free)

    def _refine(self, q_raw: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """(q_ref (n,) [rad], its error [m], usable): refined onto the target with clearance.

        Usable: clear, error below ``PRECISION_M``, |det J| at or above the robot's
        singularity threshold, inside the cone, and free (a margin of
        TOL_M is the screen's FREE verdict, which FCL cannot overturn; below it FCL decides).
        """
        opts, robot = self.opts, self.robot
        t = time.perf_counter()
        q_ref, err_ref, clear, margin = self._refine_step(q_raw, GOAL_M)
        if clear and err_ref >= PRECISION_M:  # held off by a clearance goal: closer to d_s
            q_ref, err_ref, clear, margin = self._refine_step(q_ref, CLOSE_GOAL_M)
        cone = self.cone
        precise = clear and err_ref < PRECISION_M
        regular = precise and self._regular(q_ref)
        ok = (
            regular
            and (cone is None or bool(forward(robot, q_ref)[2][0] @ cone[0] >= cone[1] - 1e-12))
            and (
                (margin >= TOL_M and not opts.fcl_all_pairs)
                or free_config(robot, q_ref, self.ob, self.d_s, self.checker, all_pairs=opts.fcl_all_pairs)
            )
        )
        self.timings["refine"] += (time.perf_counter() - t) * 1e3
        return q_ref, err_ref, bool(ok)

    def _regular(self, q: np.ndarray) -> bool:
        """|det J| of the flange Jacobian at q (6,) [rad] is at or above ``robot.singularity_det_min``; counted if not."""
        if flange_det(self.robot, q) >= self.robot.singularity_det_min:
            return True
        self.singular += 1
        return False

    def _refine_step(self, q: np.ndarray, goal_m: float) -> tuple[np.ndarray, float, bool, float]:
        """One :func:`planner.refine.refine_clear` pass with clearance goal ``goal_m`` [m]: (q, error, clear, margin)."""
        opts = self.opts
        q_ref, err_ref, clear, _, margin = refine_clear(
            self.robot, q, self.target, self.ob, self.d_s, tol_m=opts.refine_tol_m, iters=opts.refine_iters,
            damping=opts.refine_damping, goal_m=goal_m,
        )  # fmt: skip
        return q_ref, err_ref, clear, margin

    def _walk(self, q_end: np.ndarray, q_from: np.ndarray | None = None) -> int:
        """The full transition walk q_from (default: current) -> q_end within the budget left.

        Returns FREE or COLLIDING; raises :class:`BudgetSpent` when the budget ran out first.
        """
        t = time.perf_counter()
        start = self.q_cur if q_from is None else q_from
        v = check_motion(
            self.robot, start, q_end, self.ob, self.trans_safety, self.opts.max_step_m, self.checker,
            budget=self.budget.walk_allowance(),
        )  # fmt: skip
        self.budget.spent += v.samples
        self.timings["transition"] += (time.perf_counter() - t) * 1e3
        if v.status == UNFINISHED:
            raise self.budget.samples_spent()
        return int(v.status)

    def _coarse(self, q_end: np.ndarray) -> bool:
        """A few evenly spread samples of current -> q_end: True when one certainly collides."""
        t = time.perf_counter()
        hit, used = coarse_collides(
            self.robot, self.q_cur, q_end, self.ob, self.trans_safety, self.opts.coarse_samples
        )
        self.budget.spent += used
        self.timings["transition"] += (time.perf_counter() - t) * 1e3
        return bool(hit)

    # --- results ----------------------------------------------------------------------------

    def _skip(self) -> OMRMResult | None:
        """Count a collision-free candidate skipped because its transition collides; None (go on)."""
        self.budget.skipped += 1
        return None

    def _counters(self) -> dict[str, int]:
        return {
            "fcl_checks": self.checker.queries - self.fcl_before,
            "transitions_skipped": self.budget.skipped,
            "transition_samples": self.budget.spent,
            "free_at_end": self.free_end,
            "transitions_checked": self.budget.skipped + self.trans_free,
            "transitions_free": self.trans_free,
            "singular_rejected": self.singular,
        }

    def _finish(
        self, q: np.ndarray, error: float, rank: int, refined: bool, via: np.ndarray | None = None
    ) -> OMRMResult:
        minimized = False
        if self.opts.minimize_joint_change and self.opts.refine:
            better = self._minimize(q)
            if better is not None:
                q, error, refined, via, minimized = better[0], better[1], True, None, True
        return _result(
            True, q, self.q_cur, self.target, error, self.candidates, self.checked, self.timings, self.t0,
            rank=rank, refined=refined, via=via, minimized=minimized, **self._counters(),
        )  # fmt: skip

    def _minimize(self, q: np.ndarray) -> tuple[np.ndarray, float] | None:
        """(q', error [m]) with a lower RMSE to the current q on q's self-motion manifold, or None.

        q' passes every check an answer passes: within ``refine_tol_m`` of the target, joint
        limits, |det J| (in :func:`planner.refine.minimize_joint_change`), layer (a) and FCL
        at d_s, the cone, and a free straight transition (a spent budget keeps q).
        """
        opts, t = self.opts, time.perf_counter()
        q_new, err, steps = minimize_joint_change(
            self.robot, q, self.q_cur, self.target, self.ob, self.d_s, tol_m=opts.refine_tol_m
        )
        ok = (
            steps > 0
            and float(np.sum((q_new - self.q_cur) ** 2)) < float(np.sum((q - self.q_cur) ** 2))
            and flange_det(self.robot, q_new) >= self.robot.singularity_det_min
            and (
                self.cone is None
                or bool(forward(self.robot, q_new)[2][0] @ self.cone[0] >= self.cone[1] - 1e-12)
            )
            and free_config(self.robot, q_new, self.ob, self.d_s, self.checker, all_pairs=opts.fcl_all_pairs)
        )
        self.timings["refine"] += (time.perf_counter() - t) * 1e3
        if not ok:
            return None
        if opts.transition_check:
            try:
                if self._walk(q_new) != FREE:
                    return None
            except BudgetSpent:
                return None
        return q_new, err

    def _finish_last_resort(self) -> OMRMResult:
        assert self.last_resort is not None
        q, error, rank = self.last_resort
        return self._finish(q, error, rank, False)

    def _fail(self, reason: str, failure: str) -> OMRMResult:
        """``ok=False`` with ``reason`` and ``failure``, or the last resort when there is one."""
        if self.last_resort is not None:  # the search ended early, but a last-resort answer exists
            return self._finish_last_resort()
        return _result(
            False, None, self.q_cur, self.target, math.nan, self.candidates, self.checked, self.timings,
            self.t0, reason=reason, failure=failure, **self._counters(),
        )  # fmt: skip
