"""The obstacles a one-shot request plans against: its own list (cached), or a snapshot of the live world.

The planner obstacles built from a request's list are cached (:func:`cached_obstacles`, the last
``OBSTACLE_CACHE_SIZE`` distinct lists), since clients repeat the same scene. Sharing them between
requests is as safe as sharing the live world's: the planner never writes an obstacle.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterable

from planner import Obstacle
from server.api.schemas import ObstacleIn
from server.live.world import WorldView, build_obstacles

OBSTACLE_CACHE_SIZE = 64


def request_world(
    obstacles: Iterable[ObstacleIn] | None, world: WorldView
) -> tuple[tuple[Obstacle, ...], int | None]:
    """The obstacles a request plans against and the live world version (``None``: the request's own).

    Raises:
        InvalidObstacle: a request obstacle the planner rejects.
    """
    if obstacles is not None:
        return cached_obstacles(tuple(o.model_dump_json(exclude_none=True) for o in obstacles)), None
    snap = world.snapshot()
    return snap.obstacles, snap.version


@functools.lru_cache(maxsize=OBSTACLE_CACHE_SIZE)
def cached_obstacles(specs: tuple[str, ...]) -> tuple[Obstacle, ...]:
    """:func:`~server.live.world.build_obstacles` of validated obstacle models' JSON, one string each (cached).

    Raises:
        InvalidObstacle: as ``build_obstacles`` (errors are not cached).
    """
    return build_obstacles(json.loads(s) for s in specs)
