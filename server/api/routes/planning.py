"""One-shot planning: A* (``/path``), OMRM (``/reconfigure``) and the batch hybrid plan (``/plan``).

The planning runs in worker threads, never in the event loop (the feed and ``/ws/state`` keep
going), a few at a time (:func:`offload`): ``/path`` and ``/reconfigure`` in the runtime's
``planning_pool`` (``settings.planning_workers`` threads, paced to ``settings.planning_duty`` of
the wall time when its jobs run back to back: ``server.live.pacing``), ``/plan`` in its
``batch_pool`` (``settings.batch_workers``), so that a plan of seconds never holds up the
millisecond requests. Requests beyond that wait in the pool's queue, holding nothing; one whose
client left before its turn is dropped from the queue (the awaiting coroutine's cancellation
cancels the queued job). Request obstacles apply to that request only; without them the live
world is used as one snapshot.

The handlers return their response model already serialised (:func:`_json`), so FastAPI does not
validate it a second time; ``response_model`` keeps the documented schema. They take the one
``RuntimeDep`` and pick the planner, world and settings from it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import replace
from functools import partial

import numpy as np
from fastapi import APIRouter, Response
from pydantic import BaseModel

from planner import HybridPlanner, PlanResult, tool_position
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
    error_responses,
)
from server.controller.remote import RemoteState
from server.deps import RuntimeDep
from server.live.request_obstacles import request_world
from server.live.state import RobotState
from server.live.world import WorldView
from server.settings import Settings

router = APIRouter(tags=["planning"], responses=error_responses(403, 409, 413, 422))


def _json(model: BaseModel) -> Response:
    return Response(model.model_dump_json(), media_type="application/json")


async def offload(pool: Executor, fn: Callable[[], Response]) -> Response:
    """Run ``fn`` in one of ``pool``'s threads (queued when all are busy)."""
    return await asyncio.get_running_loop().run_in_executor(pool, fn)


def _timing(values: np.ndarray) -> TimingSummary:
    if len(values) == 0:
        return TimingSummary(count=0)
    return TimingSummary(count=len(values), median=float(np.median(values)), max=float(np.max(values)))


@router.post("/path", response_model=PathResponse)
async def plan_path(body: PathRequest, rt: RuntimeDep) -> Response:
    """A* tool path from ``start`` to ``goal`` around the (inflated) obstacles.

    422 when start or goal lies outside the grid or inside an inflated obstacle; 409 when no path exists.
    """
    return await offload(rt.planning_pool, partial(_path, body, rt.planner, rt.world))


def _path(body: PathRequest, planner: HybridPlanner, world: WorldView) -> Response:
    obstacles, version = request_world(body.obstacles, world)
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
    return _json(out)


@router.post("/reconfigure", response_model=ReconfigureResponse)
async def reconfigure(body: ReconfigureRequest, rt: RuntimeDep) -> Response:
    """OMRM: the free database configuration reaching ``position`` nearest to ``q`` (RMSE ranking).

    A complete search (``OMRMOptions.complete``): no soft latency bound, one hard wall-time
    bound (``planner.omrm.COMPLETE_BUDGET_MS``). 422 when no stored configuration reaches the
    position; 409 with the reason and the search's counters (``search``: ``failure`` is
    ``none_free`` when every candidate is shown colliding at its end or in its transition,
    ``budget`` when the hard bound ended the search first).
    """
    return await offload(
        rt.planning_pool, partial(_reconfigure, body, rt.planner, rt.world, rt.settings.reconfigure_budget_ms)
    )


def _reconfigure(
    body: ReconfigureRequest, planner: HybridPlanner, world: WorldView, budget_ms: float
) -> Response:
    q = planner.check_joint_limits(body.q)
    obstacles, version = request_world(body.obstacles, world)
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
    return _json(out)


def _subsample(result: PlanResult, max_samples: int) -> tuple[np.ndarray, bool]:
    n = len(result.times)
    if n <= max_samples:
        return np.arange(n), False
    idx = np.unique(np.linspace(0, n - 1, max_samples).round().astype(int))
    return idx, True


@router.post("/plan", response_model=PlanResponse)
async def plan(body: PlanRequest, rt: RuntimeDep) -> Response:
    """The batch hybrid plan from ``q_start`` (default: the arm's configuration) to ``goal``.

    The world (the request's obstacles, or the live world at the time of the request) is held
    static for the whole simulated run. 422: goal out of the grid, inside an inflated obstacle or
    out of reach; 409: no path, or the start closer than the safety distance to an obstacle.
    """
    return await offload(rt.batch_pool, partial(_plan, body, rt.planner, rt.world, rt.state, rt.settings))


def _plan(
    body: PlanRequest,
    planner: HybridPlanner,
    world: WorldView,
    state: RobotState | RemoteState,
    settings: Settings,
) -> Response:
    if body.q_start is not None:
        q0 = planner.check_joint_limits(body.q_start, "q_start")
    else:
        q0 = state.snapshot().q.copy()
    obstacles, version = request_world(body.obstacles, world)
    options = planner.options.with_request(safety_distance=body.safety_distance, mode=body.mode)
    planner.check_start(q0, obstacles, options)
    goal = np.array(body.goal)
    planner.check_goal(q0, goal, obstacles, options)
    result = planner.plan(
        q0, goal, lambda t: obstacles, dt=body.dt, max_duration_s=body.max_duration_s, options=options
    )
    idx, subsampled = _subsample(result, body.max_samples or settings.max_plan_samples)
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
    return _json(out)
