import os

from fastapi import APIRouter

from server.api.schemas import ControllerHealth, ControlStats, HealthResponse, error_responses
from server.deps import Authorized, ControlDep, RuntimeDep
from server.errors import ControllerUnavailable
from server.runtime import Runtime

router = APIRouter(tags=["service"])
PATH_KEYS = frozenset({"path"})  # summary entries that name a file: never on /health


def controller_health(rt: Runtime) -> ControllerHealth:
    """The controller's mode, process and priority. Raises ControllerUnavailable when its process is gone."""
    link = rt.controller
    if link is None:
        return ControllerHealth(mode="inline", pid=os.getpid(), priority="the API process's", api_link=None)
    if not link.alive:
        raise ControllerUnavailable(link.failure or "the controller process is not running")
    assert link.ready is not None
    return ControllerHealth(
        mode="process", pid=link.ready.pid, priority=link.ready.priority, api_link=rt.control.link_down
    )


@router.get("/health", responses=error_responses(503))
async def health(rt: RuntimeDep) -> HealthResponse:
    """Liveness and a summary: robot, database, world version, obstacle feed age.

    Shows no filesystem path, with or without a token (``hybrid-planner db info`` shows the
    database's file locally). Answered in the event loop (no worker thread): it only reads
    snapshots, so a liveness probe does not queue behind the thread pool under load.

    503 ``ControllerUnavailable`` when the controller process has died (nothing reaches the arm)."""
    controller = controller_health(rt)
    snap = rt.world.snapshot()
    db = rt.database_summary()
    return HealthResponse(
        status="ok",
        robot=rt.robot.name,
        database=None if db is None else {k: v for k, v in db.items() if k not in PATH_KEYS},
        world_version=snap.version,
        feed_age_s=snap.feed_age(),
        feed_stale=rt.control.feed_stale,
        viewer_port=rt.viewer.port if rt.viewer is not None else None,
        controller=controller,
    )


@router.get("/stats", responses=error_responses(503))
def stats(control: ControlDep) -> ControlStats:
    """Control loop: tick compute time and decision latency (a world version's arrival to the
    end of the first tick that planned with it) over the recent window [ms]."""
    return ControlStats(**control.stats())


@router.delete("/stats", dependencies=[Authorized], responses=error_responses(401, 403, 503))
def reset_stats(control: ControlDep) -> ControlStats:
    """Clear the recent windows (tick count stays); returns the emptied statistics."""
    control.reset_stats()
    return ControlStats(**control.stats())
