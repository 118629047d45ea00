"""The one-shot planning answers (``/path``, ``/reconfigure``, ``/plan``) as JSON, wherever they run.

Pure functions of the request, a planner and the obstacles to plan against: the API runs them in
its planning processes (``server.live.workers``) or, with ``planning="thread"``, in its threads.
Each returns the response model already serialised, so FastAPI does not validate it a second
time; planner errors are raised as they are (``server.errors`` maps them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from planner import HybridPlanner, Obstacle, PlanResult, tool_position
from server.api.schemas import (
    EventPublic,
    JointChange,
    PathRequest,
    PathResponse,
    PlanRequest,
    PlanResponse,
    ReconfigureRequest,
    ReconfigureResponse,
    TimingSummary,
)

Obstacles = Sequence[Obstacle]


def _timing(values: np.ndarray) -> TimingSummary:
    if len(values) == 0:
        return TimingSummary(count=0)
    return TimingSummary(count=len(values), median=float(np.median(values)), max=float(np.max(values)))


def path_json(planner: HybridPlanner, body: PathRequest, obstacles: Obstacles, version: int | None) -> bytes:
    """``POST /path``'s answer (JSON) against ``obstacles`` (``version``: the live world's; None: the request's)."""
    options = planner.options.with_request(
        safety_distance=body.safety_distance,
        ee_clearance=body.ee_clearance,
        shortcut=body.shortcut,
    )
    res = planner.path(np.array(body.start), np.array(body.goal), obstacles, options)
    out = PathResponse(
        waypoints=res.waypoints.tolist(),
        cells=len(res.cells),
        length_m=res.length_m,
        time_ms=res.time_ms,
        expanded=res.expanded,
        inflation_m=planner.inflation(options),
        world_version=version,
    )
    return out.model_dump_json().encode()


def reconfigure_json(
    planner: HybridPlanner,
    body: ReconfigureRequest,
    obstacles: Obstacles,
    version: int | None,
    budget_ms: float,
) -> bytes:
    """``POST /reconfigure``'s answer (JSON): OMRM's complete search within ``budget_ms``, then the fallback."""
    q = planner.check_joint_limits(body.q)
    options = replace(
        planner.options.with_request(safety_distance=body.safety_distance).omrm,
        refine=body.refine,
        transition_check=body.transition_check,
    ).complete(budget_ms)
    target = np.array(body.position)
    found = planner.reconfigure_or_plan(q, target, obstacles, options)
    res = found.omrm
    if found.path is None:
        res.raise_for_failure()
    answer = found.q
    assert answer is not None
    if found.path is None:
        change = JointChange(rmse_rad=res.joint_change_rmse, mean_abs_rad=res.joint_change_mean_abs)
        error, timings = res.position_error, dict(res.timings_ms)
    else:  # the fallback's path ends on a database candidate (within zeta of the target)
        d = answer - q
        change = JointChange(rmse_rad=float(np.sqrt(np.mean(d**2))), mean_abs_rad=float(np.mean(np.abs(d))))
        error = float(np.linalg.norm(tool_position(planner.robot, answer)[0] - target))
        fallback_ms = found.fallback.time_ms if found.fallback is not None else 0.0
        timings = {**res.timings_ms, "fallback": fallback_ms}
        timings["total"] = res.timings_ms.get("total", 0.0) + fallback_ms
    out = ReconfigureResponse(
        q=answer.tolist(),
        joint_change=change,
        position_error=error,
        candidates=res.candidates,
        checked=res.checked,
        rank=res.rank if found.path is None else None,
        refined=res.refined if found.path is None else False,
        via=None if res.via is None or found.path is not None else res.via.tolist(),
        path=None if found.path is None else found.path.tolist(),
        timings_ms=timings,
        world_version=version,
    )
    return out.model_dump_json().encode()


def _subsample(result: PlanResult, max_samples: int) -> tuple[np.ndarray, bool]:
    n = len(result.times)
    if n <= max_samples:
        return np.arange(n), False
    idx = np.unique(np.linspace(0, n - 1, max_samples).round().astype(int))
    return idx, True


def plan_json(
    planner: HybridPlanner,
    body: PlanRequest,
    obstacles: Obstacles,
    version: int | None,
    q_now: np.ndarray,
    max_samples: int,
) -> bytes:
    """``POST /plan``'s answer (JSON) from ``body.q_start``, else ``q_now`` (6,) [rad] (the arm's at the request)."""
    q0 = planner.check_joint_limits(body.q_start, "q_start") if body.q_start is not None else q_now
    options = planner.options.with_request(safety_distance=body.safety_distance, mode=body.mode)
    planner.check_start(q0, obstacles, options)
    goal = np.array(body.goal)
    planner.check_goal(q0, goal, obstacles, options)
    result = planner.plan(
        q0, goal, lambda t: obstacles, dt=body.dt, max_duration_s=body.max_duration_s, options=options
    )
    idx, subsampled = _subsample(result, body.max_samples or max_samples)
    out = PlanResponse(
        reached_goal=result.reached_goal,
        final_state=result.final_state,
        duration_s=float(result.times[-1]),
        ticks=len(result.times) - 1,
        subsampled=subsampled,
        times=result.times[idx].tolist(),
        q=result.q[idx].tolist(),
        tool=result.tool[idx].tolist(),
        waypoints=result.waypoints.tolist(),
        events=[EventPublic.model_validate(replace(e, id=i)) for i, e in enumerate(result.events, 1)],
        astar_ms=_timing(result.astar_ms),
        omrm_ms=_timing(result.omrm_ms),
        max_tracking_error_m=float(np.max(result.tracking_error)) if len(result.tracking_error) else None,
        world_version=version,
    )
    return out.model_dump_json().encode()
