"""The fast search of Algorithm 1: ranking, screening, refinement and the transition check.

See :mod:`planner.omrm` for what it does and why; :mod:`planner.omrm.literal` is the literal
algorithm it is measured against.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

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
from planner.refine import refine_clear

from .common import _prepare, _result, _timings, _transition_safety, _verify_start, default_checker
from .options import _DEFAULT_OPTIONS, CLOSE_GOAL_M, PRECISION_M, CandidateSource, OMRMOptions, OMRMResult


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

    def finish(
        q: np.ndarray, error: float, rank: int, refined: bool, via: np.ndarray | None = None
    ) -> OMRMResult:
        return _result(
            True, q, q_cur, error, C, checked, T, t0, rank=rank, refined=refined, via=via,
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

    def walk(q_end: np.ndarray, q_from: np.ndarray = q_cur) -> int:
        """Full transition walk q_from -> q_end within what is left of the budget."""
        nonlocal work
        t = perf()
        v = check_motion(
            robot, q_from, q_end, ob, trans_safety, step, ch, budget=max(budget - work, 1) if budget else 0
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
        raw_status = -1  # the walk q_cur -> q_raw: not walked yet
        if opts.refine:
            t = perf()
            q_ref, err_ref, clear, _, margin = refine_clear(
                robot, q_raw, x, ob, d_s, tol_m=opts.refine_tol_m, iters=opts.refine_iters,
                damping=opts.refine_damping,
            )  # fmt: skip
            if clear and err_ref >= PRECISION_M:  # held off by a clearance goal: closer to d_s
                q_ref, err_ref, clear, _, margin = refine_clear(
                    robot, q_ref, x, ob, d_s, tol_m=opts.refine_tol_m, iters=opts.refine_iters,
                    damping=opts.refine_damping, goal_m=CLOSE_GOAL_M,
                )  # fmt: skip
            # ``clear`` with a margin of TOL_M is layer (a)'s FREE verdict (FCL cannot
            # overturn it); below that margin FCL decides the open pairs.
            ok = (
                clear
                and err_ref < PRECISION_M
                and (cone is None or bool(forward(robot, q_ref)[2][0] @ cone[0] >= cone[1] - 1e-12))
                and (
                    (margin >= TOL_M and not opts.fcl_all_pairs)
                    or free_config(robot, q_ref, ob, d_s, ch, all_pairs=opts.fcl_all_pairs)
                )
            )
            T["refine"] += (perf() - t) * 1e3
            via = None
            if ok and opts.transition_check:
                status = walk(q_ref)
                if status == COLLIDING and opts.via_unrefined:
                    # The straight motion to the refined configuration collides: pass through
                    # the unrefined one (its own motion checked), then make the small
                    # refinement motion (checked too).
                    raw_status = walk(q_raw)
                    status = walk(q_ref, q_raw) if raw_status == FREE else raw_status
                    via = q_raw
                if status == UNFINISHED or raw_status == UNFINISHED:
                    return fail(budget_reason)
                ok = status == FREE
            if ok:
                if via is not None:
                    via.setflags(write=False)
                return finish(q_ref, err_ref, rank, True, via)
            if raw_status == COLLIDING:
                skipped += 1
                continue
            if coarse_pending and raw_status != FREE and coarse(q_raw):
                skipped += 1
                continue
            if opts.require_refined:
                unrefinable += 1
                continue
            if fallback is not None:
                continue
        # Unrefined: the answer (refinement off) or, the first time a candidate cannot be
        # refined, the last resort kept in reserve.
        status = (raw_status if raw_status >= 0 else walk(q_raw)) if opts.transition_check else FREE
        if status == UNFINISHED:
            return fail(budget_reason)
        if status != FREE:
            skipped += 1
            continue
        if not opts.refine:
            return finish(q_raw, err_raw, rank, False)
        fallback = (q_raw, err_raw, rank)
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
