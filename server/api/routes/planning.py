"""One-shot planning: A* (``/path``), OMRM (``/reconfigure``) and the batch hybrid plan (``/plan``).

The planning never runs in the event loop: ``/path`` and ``/reconfigure`` go to the runtime's
``planning_pool``, ``/plan`` to its ``batch_pool`` (``server.live.workers``: worker processes on
the same database file by default, ``settings.planning``), so that a plan of seconds never holds
up the millisecond requests. A pool holds at most ``settings.planning_queue`` requests; one more
is refused with 429 and ``Retry-After``. Request obstacles apply to that request only (validated
here, before the pool); without them the live world is used as one snapshot, taken here.

The answers (:mod:`server.live.oneshot`) come back as JSON already, so FastAPI does not validate
them a second time; ``response_model`` keeps the documented schema.
"""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Response

from server.api.schemas import (
    PathRequest,
    PathResponse,
    PlanRequest,
    PlanResponse,
    ReconfigureRequest,
    ReconfigureResponse,
    error_responses,
)
from server.deps import RuntimeDep
from server.live.request_obstacles import request_world

router = APIRouter(tags=["planning"], responses=error_responses(403, 409, 413, 422, 503))


@router.post("/path", response_model=PathResponse, responses=error_responses(429))
async def plan_path(body: PathRequest, rt: RuntimeDep) -> Response:
    """A* tool path from ``start`` to ``goal`` around the (inflated) obstacles.

    422 when start or goal lies outside the grid or inside an inflated obstacle; 409 when no path exists.
    """
    obstacles, version = request_world(body.obstacles, rt.world)
    return await rt.planning_pool.run("path", body, obstacles, version)


@router.post("/reconfigure", response_model=ReconfigureResponse, responses=error_responses(429))
async def reconfigure(body: ReconfigureRequest, rt: RuntimeDep) -> Response:
    """OMRM: the free database configuration reaching ``position`` nearest to ``q`` (RMSE ranking).

    A complete search (``OMRMOptions.complete``): no soft latency bound, one hard wall-time
    bound (``planner.omrm.COMPLETE_BUDGET_MS``). 422 when no stored configuration reaches the
    position; 409 with the reason and the search's counters (``search``: ``failure`` is
    ``none_free`` when every candidate is shown colliding at its end or in its transition,
    ``budget`` when the hard bound ended the search first).
    """
    obstacles, version = request_world(body.obstacles, rt.world)
    return await rt.planning_pool.run(
        "reconfigure", body, obstacles, version, rt.settings.reconfigure_budget_ms
    )


@router.post("/plan", response_model=PlanResponse, responses=error_responses(429))
async def plan(body: PlanRequest, rt: RuntimeDep) -> Response:
    """The batch hybrid plan from ``q_start`` (default: the arm's configuration) to ``goal``.

    The world (the request's obstacles, or the live world at the time of the request) is held
    static for the whole simulated run. 422: goal out of the grid, inside an inflated obstacle or
    out of reach; 409: no path, or the start closer than the safety distance to an obstacle.
    """
    obstacles, version = request_world(body.obstacles, rt.world)
    q_now = np.array(rt.state.snapshot().q)
    return await rt.batch_pool.run("plan", body, obstacles, version, q_now, rt.settings.max_plan_samples)
