"""Load every compiled kernel OMRM can reach, so that no query pays for it.

numba loads a kernel from its on-disk cache (or compiles it) on its first call in a process,
and which kernels a query reaches depends on its scene: the lazy ranking past the first batch,
walk samples that FCL decides, the coarse transition check after a failed refinement, the
literal reference. A query that is the first to reach one pays for the load. :func:`warm_up`
calls each of them once
on a small scene of its own; :data:`KERNELS` lists them (tests/test_omrm.py checks, in a fresh
process, that every one is loaded afterwards).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from planner.collision import (
    FclChecker,
    ObstacleSet,
    check_motion,
    clearance_state,
    coarse_collides,
    forward,
    free_config,
    pairs_open,
)
from planner.kinematics import tool_position
from planner.obstacles import make_obstacle
from planner.omrm.ranking import select_next
from planner.omrm.screening import Screener
from planner.refine import flange_det, minimize_joint_change, refine_clear, refine_configuration

from .literal import reconfigure_literal
from .options import CandidateSource, OMRMOptions
from .search import reconfigure

# (module, kernel) of every compiled function that OMRM (the lazy ranking's buckets included:
# the screening switches to them past the first batch), its literal reference, free_candidates
# and select_next reach from Python.
KERNELS = (
    ("planner.database.query", "_query_kernel"),
    ("planner.database.query", "_joints_kernel"),
    ("planner.omrm.ranking", "_rmse_compact_top"),
    ("planner.omrm.ranking", "_rmse_kernel"),
    ("planner.omrm.ranking", "_adjust_rows"),
    ("planner.omrm.ranking", "_bucket_kernel"),
    ("planner.omrm.ranking", "_next_batch"),
    ("planner.omrm.ranking", "_select_large"),
    ("planner.omrm.screening", "_screen_kernel"),
    ("planner.collision.bounds", "_state_kernel"),
    ("planner.collision.bounds", "_classify_config_kernel"),
    ("planner.collision.bounds", "_classify_kernel"),
    ("planner.kinematics.capsules", "_fk_kernel"),
    ("planner.collision.fcl_checker", "_capsule_poses_kernel"),
    ("planner.collision.walk", "_coarse_kernel"),
    ("planner.collision.walk", "_motion_kernel"),
    ("planner.refine.clear", "_refine_clear_kernel"),
    ("planner.refine.dls", "_refine_kernel"),
    ("planner.refine.nullspace", "_flange_det"),
    ("planner.refine.nullspace", "_nullspace_kernel"),
)


def _scene(db: CandidateSource) -> tuple[np.ndarray, np.ndarray, Any] | None:
    """A configuration, a target near its tool point that the database answers, its candidates."""
    robot = db.robot
    q = np.zeros(robot.n_joints)
    if robot.n_joints == 6:  # the usual home of a UR-type arm: elbow up, tool down
        q[:5] = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2)
    q = np.clip(q, robot.lower, robot.upper)
    x = tool_position(robot, q)[0]
    for scale in (1.0, 0.8, 0.6):
        target = np.array([x[0] * scale, x[1] * scale, x[2]])
        cands = db.query(target)
        if len(cands):
            return q, target, cands
    return None


def warm_up(db: CandidateSource, safety_distance: float = 0.02, *, reverse: bool = False) -> float:
    """Call every kernel of :data:`KERNELS` once; returns the seconds it took (0 if no scene fits).

    ``reverse``: take the steps in the opposite order. A second process warming up the same
    on-disk cache in reverse (the service's first start, ``server.precompile``) compiles the
    other half of the kernels while this one compiles the first; each loads what the other saved.
    """
    t0 = time.perf_counter()
    scene = _scene(db)
    if scene is None:
        return 0.0
    steps = _steps(db, safety_distance, *scene)
    for step in reversed(steps) if reverse else steps:
        step()
    return time.perf_counter() - t0


def _steps(
    db: CandidateSource, safety_distance: float, q: np.ndarray, target: np.ndarray, cands: Any
) -> list:
    """The warm-up's calls, each a closure, on a box beside the arm and a capsule near the tool."""
    robot = db.robot
    tool = tool_position(robot, q)[0]
    ob = ObstacleSet.from_obstacles(
        [
            make_obstacle("warm-up-box", "box", tool + np.array([0.0, 0.0, 0.25]), size=[0.1, 0.1, 0.1]),
            make_obstacle(
                "warm-up-arm", "capsule", tool + np.array([0.15, 0.0, 0.0]), radius=0.04, length=0.2
            ),
        ]
    )
    checker = FclChecker(robot)
    d_s = float(safety_distance)
    opts = OMRMOptions(safety_distance=d_s)
    bare = OMRMOptions(safety_distance=d_s, refine=False, transition_check=False)
    q2 = np.clip(q + 0.1, robot.lower, robot.upper)
    key = np.linspace(1.0, 0.0, 80)  # select_next, both sizes (free_candidates takes the small one)

    def screen() -> None:
        s = Screener(robot, cands.index, cands.joints, q, ob, d_s, 1, None)
        while s.next(8) >= 0:  # past the first batch: the lazy ranking's buckets
            pass

    return [
        lambda: reconfigure(db, q, target, ob, opts, checker),
        lambda: reconfigure(db, q, target, ob, bare, checker),
        lambda: reconfigure_literal(db, q, target, ob, opts, checker),
        screen,
        lambda: select_next(key, -math.inf, -1, 4),
        lambda: select_next(key, -math.inf, -1, 70),
        lambda: coarse_collides(robot, q, q2, ob, d_s, 4),
        lambda: check_motion(robot, q, q2, ob, d_s, 0.01, checker),
        lambda: clearance_state(robot, q, ob, d_s),
        lambda: free_config(robot, q, ob, d_s, checker, all_pairs=True),
        lambda: checker.is_free(q, ob, d_s, self_check=False, pairs=pairs_open(robot, q, ob, d_s)),
        lambda: refine_clear(robot, q2, target, ob, d_s),
        lambda: refine_configuration(robot, q2, target),
        lambda: flange_det(robot, q),
        lambda: minimize_joint_change(robot, q2, q, target, ob, d_s),
        lambda: forward(robot, q),
    ]
