"""Algorithm 1 as written: the reference :func:`planner.omrm.reconfigure` is checked against."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import numpy as np

from planner.collision import FclChecker, ObstacleSet
from planner.obstacles import Obstacle
from planner.omrm.ranking import _adjust_rows, _rmse_kernel

from .common import _prepare, _result, _timings, _verify_start, default_checker
from .options import NONE_FREE, UNREACHABLE, CandidateSource, OMRMOptions, OMRMResult


def reconfigure_literal(
    db: CandidateSource,
    q_current: object,
    target: object,
    obstacles: ObstacleSet | Iterable[Obstacle] | None,
    options: OMRMOptions | None = None,
    checker: FclChecker | None = None,
) -> OMRMResult:
    """Algorithm 1 as written: full argsort by RMSE, FCL on each ranked candidate in turn.

    The reference of the fast search (tests and benchmarks). Uses only ``options.safety_distance`` and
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
            False, None, q_cur, x, math.nan, 0, 0, T, t0, reason=f"no database candidates: {cands.reason}",
            failure=UNREACHABLE,
        )  # fmt: skip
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
                x,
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
        x,
        math.nan,
        C,
        C,
        T,
        t0,
        reason=f"no alternative configuration: all {C} candidates collide",
        failure=NONE_FREE,
        fcl_checks=ch.queries - fcl_before,
    )
