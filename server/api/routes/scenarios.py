"""The shipped scenarios, and their server-side replay into the live world (``/replay``)."""

from __future__ import annotations

from fastapi import APIRouter

from planner import list_scenarios, load_shipped_scenario
from server.api.schemas import ReplayPublic, ReplayRequest, ScenarioPublic, error_responses
from server.deps import Authorized, ReplayDep

router = APIRouter(tags=["scenarios"])


@router.get("/scenarios", responses=error_responses())
def scenarios() -> list[ScenarioPublic]:
    """Every shipped scenario: goal, start, duration and obstacle ids."""
    out = []
    for name, summary in list_scenarios():
        sc = load_shipped_scenario(name)
        out.append(
            ScenarioPublic(
                name=name,
                description=summary,
                goal=list(sc.goal),
                start_q=None if sc.start_q is None else list(sc.start_q),
                start_position=None if sc.start_position is None else list(sc.start_position),
                duration_s=sc.last_event_s(),
                obstacles=[o.id for o in sc.obstacles],
            )
        )
    return out


@router.get("/replay", responses=error_responses(503))
def replay_status(replay: ReplayDep) -> ReplayPublic:
    return ReplayPublic(**replay.status())


@router.post("/replay", dependencies=[Authorized], responses=error_responses(401, 403, 404, 413, 422, 503))
def start_replay(body: ReplayRequest, replay: ReplayDep) -> ReplayPublic:
    """Replay a shipped scenario's obstacles into the world through the feed's ingestion path.

    Replaces a replay in progress; 404 for a name that is not a shipped scenario (the message lists
    the shipped names; no file is opened for it), and the replay in progress goes on.
    After the last event + 1 s the final scene keeps being sent (or the replay loops) until
    ``DELETE /replay``; then the feed goes silent and the watchdog halts a running task.
    """
    replay.start(body.scenario, rate_hz=body.rate_hz, loop=body.loop)
    return ReplayPublic(**replay.status())


@router.delete("/replay", dependencies=[Authorized], responses=error_responses(401, 403, 503))
def stop_replay(replay: ReplayDep) -> ReplayPublic:
    replay.stop()
    return ReplayPublic(**replay.status())
