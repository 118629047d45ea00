"""What the routes and the task manager share on the way into the planner.

- :func:`request_world`: a request's own obstacles, or a snapshot of the live world; the
  planner obstacles built from a request's list are cached (:func:`cached_obstacles`, the last
  ``OBSTACLE_CACHE_SIZE`` distinct lists): clients repeat the same scene, and building is
  ~35 us an obstacle. Sharing them is as safe as sharing the live world's, which the control
  loop and every request already read at once: the planner never writes an obstacle;
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Iterable

import numpy as np

from planner import (
    Obstacle,
)
from server.api.schemas import ObstacleIn
from server.live.world import World, build_obstacles

log = logging.getLogger(__name__)

OBSTACLE_CACHE_SIZE = 64

# The paper's simulation set-up (paper-sim-1): start, goal and the box that forces a reconfiguration.
WARM_UP_Q = np.array([3.088992, -1.761026, 1.896187, -1.729074, -1.612932, 0.0])
WARM_UP_GOAL = np.array([0.45, 0.25, 0.25])


def request_world(
    obstacles: Iterable[ObstacleIn] | None, world: World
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
