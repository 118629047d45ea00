from fastapi import APIRouter

from server.api.schemas import ObstaclePublic, ObstaclesPut, WorldPublic, error_responses
from server.deps import Authorized, WorldDep
from server.live.world import WorldSnapshot, build_obstacles

router = APIRouter(prefix="/obstacles", tags=["obstacles"])


def world_public(snap: WorldSnapshot) -> WorldPublic:
    return WorldPublic(
        version=snap.version,
        obstacles=[ObstaclePublic(**o.to_dict()) for o in snap.obstacles],
        stamp=snap.feed_stamp,
        feed_age_s=snap.feed_age(),
    )


@router.get("", responses=error_responses())
def get_obstacles(world: WorldDep) -> WorldPublic:
    """The current obstacles and the world version."""
    return world_public(world.snapshot())


@router.put("", dependencies=[Authorized], responses=error_responses(401, 403, 413, 422, 503))
def put_obstacles(body: ObstaclesPut, world: WorldDep) -> WorldPublic:
    """Replace the whole world (all or nothing); bumps the version."""
    obstacles = build_obstacles(o.model_dump() for o in body.obstacles)
    return world_public(world.replace(obstacles))


@router.delete("/{obstacle_id}", dependencies=[Authorized], responses=error_responses(401, 403, 404, 503))
def delete_obstacle(obstacle_id: str, world: WorldDep) -> WorldPublic:
    """Remove one obstacle; 404 (listing the known ids) when there is none with that id."""
    return world_public(world.remove(obstacle_id))
