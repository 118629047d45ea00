"""Benchmark of the fallback planner: the compiled RRT-Connect against OMPL's on the same problems.

Problems (seeded, ``PROBLEMS`` of them; ``QUICK_PROBLEMS`` with ``--quick``): a person (a
vertical capsule, r 0.15 m, 1.2 m) and a box on the table, both placed at random in front of
the arm; a free start configuration (random, tool above the table); a goal waypoint, the tool
position of another random free configuration, whose nearest free database candidate the
straight joint motion from the start cannot reach (it collides). Goals: the database's free
candidates for the waypoint (:func:`planner.omrm.free_candidates`, 5 nearest by RMSE, as
:func:`planner.fallback.plan_to_target` takes them), the same for both planners.

Per problem, interleaved: :func:`planner.fallback.plan_to_target` (the compiled RRT-Connect,
its path verified by the exact motion check) and :func:`planner.fallback.plan_joint_path`
(OMPL's RRT-Connect with the layered validity check, simplification and the exact check of
every segment), both with a ``BUDGET_S`` budget. Times are wall times of the planner call
(the goal set chosen beforehand for both). Every path returned is then checked independently
with :func:`benchmarks.compare.path_contacts` (fresh FCL checker, safety 0, samples at most
1 cm of capsule motion apart): ``contacts`` counts the paths with a contact.

Some generated problems have no solution (a goal set or a start in a pocket the person and
the box close). ``success_rate`` counts every problem; ``success_rate_feasible`` only those
with a known solution: a verified path from either planner within the budget, or from OMPL
given ``FEASIBILITY_S``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.baselines import path_length
from benchmarks.compare import path_contacts
from planner.collision import FclChecker, ObstacleSet, fast_free, motion_free
from planner.kinematics import tool_position
from planner.obstacles import make_obstacle
from planner.omrm import free_candidates

PROBLEMS = 60
QUICK_PROBLEMS = 12
BUDGET_S = 0.5
FEASIBILITY_S = 5.0  # OMPL's budget on a problem no planner solved in BUDGET_S
SAFETY_M = 0.02
N_GOALS = 5
SEED = 16


@dataclass(frozen=True)
class Problem:
    """One fallback problem: start (6,) [rad], waypoint (3,) [m], goals (G, 6) [rad], obstacles."""

    index: int
    q_start: np.ndarray
    target: np.ndarray
    goals: np.ndarray
    obstacles: ObstacleSet


def _scene(rng: np.random.Generator) -> ObstacleSet:
    """A person (vertical capsule) and a box on the table, in front of the arm."""
    ang = rng.uniform(-1.2, 1.2)
    r = rng.uniform(0.55, 0.8)
    person = make_obstacle(
        "person", "capsule", (r * np.cos(ang), r * np.sin(ang), 0.75), radius=0.15, length=1.2
    )
    bang = ang + rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.2)
    br = rng.uniform(0.35, 0.6)
    size = rng.uniform((0.15, 0.15, 0.15), (0.35, 0.35, 0.4))
    box = make_obstacle("box", "box", (br * np.cos(bang), br * np.sin(bang), size[2] / 2), size=tuple(size))
    return ObstacleSet.from_obstacles([person, box])


def _free_random(robot: Any, ob: ObstacleSet, rng: np.random.Generator, checker: FclChecker) -> np.ndarray:
    """A random free configuration (joints in [-pi, pi]) with the tool above 0.1 m."""
    while True:
        Q = rng.uniform(-np.pi, np.pi, (64, 6))
        ok = fast_free(robot, Q, ob, SAFETY_M, checker) & (tool_position(robot, Q)[:, 2] > 0.1)
        if ok.any():
            return Q[np.flatnonzero(ok)[0]]


def problems(db: Any, count: int, seed: int = SEED) -> list[Problem]:
    """``count`` seeded problems (see the module docstring)."""
    robot = db.robot
    checker = FclChecker(robot)
    rng = np.random.default_rng(seed)
    out: list[Problem] = []
    while len(out) < count:
        ob = _scene(rng)
        q0 = _free_random(robot, ob, rng, checker)
        target = tool_position(robot, _free_random(robot, ob, rng, checker))[0]
        goals = free_candidates(db, q0, target, ob, safety_distance=SAFETY_M, limit=N_GOALS, checker=checker)
        if len(goals) == 0 or motion_free(robot, q0, goals.q[0], ob, SAFETY_M, 0.01, checker)[0]:
            continue
        out.append(Problem(len(out), q0, target, np.array(goals.q), ob))
    return out


def _ompl(
    db: Any, p: Problem, checker: FclChecker, seed: int, budget_s: float = BUDGET_S
) -> tuple[bool, float, np.ndarray | None]:
    from benchmarks.baselines import sampling as S
    from planner import fallback

    robot = db.robot
    validity = S.StateValidity(robot, p.obstacles, SAFETY_M, checker=checker)
    t0 = time.perf_counter()
    res = fallback.plan_joint_path(
        p.q_start, p.goals, validity, lower=robot.lower, upper=robot.upper, time_limit_s=budget_s,
        motion_check=lambda a, b: motion_free(robot, a, b, p.obstacles, SAFETY_M, 0.01, checker)[0], seed=seed,
    )  # fmt: skip
    return res.ok, (time.perf_counter() - t0) * 1e3, res.path


def _compiled(db: Any, p: Problem, checker: FclChecker, seed: int) -> tuple[bool, float, np.ndarray | None]:
    from planner.rrt import rrt_connect

    t0 = time.perf_counter()
    res = rrt_connect(db.robot, p.q_start, p.goals, p.obstacles, SAFETY_M, time_limit_s=BUDGET_S, checker=checker,
                      seed=seed)  # fmt: skip
    return res.ok, (time.perf_counter() - t0) * 1e3, res.path


def _summary(
    prefix: str, rows: list[tuple[bool, float, np.ndarray | None]], contacts: list[bool], feasible: list[bool]
) -> dict:
    ok = [r for r in rows if r[0]]
    solved_feasible = sum(r[0] for r, f in zip(rows, feasible, strict=True) if f)
    times = np.array([r[1] for r in ok]) if ok else np.array([np.nan])
    lengths = np.array([path_length(r[2]) for r in ok]) if ok else np.array([np.nan])
    return {
        f"{prefix}success_rate": len(ok) / len(rows),
        f"{prefix}success_rate_feasible": solved_feasible / max(sum(feasible), 1),
        f"{prefix}time_ms_median": float(np.median(times)),
        f"{prefix}time_ms_p99": float(np.percentile(times, 99)),
        f"{prefix}time_ms_all_median": float(np.median([r[1] for r in rows])),
        f"{prefix}path_length_rad_median": float(np.median(lengths)),
        f"{prefix}contacts": int(sum(contacts)),
    }


def run(quick: bool = False) -> dict:
    """Both planners on every problem, interleaved; metrics of the compiled one unprefixed, OMPL's ``ompl_``."""
    from planner import database
    from planner.rrt import rrt_connect

    db = database.ensure_database(progress=False)
    robot = db.robot
    count = QUICK_PROBLEMS if quick else PROBLEMS
    t0 = time.perf_counter()
    probs = problems(db, count)
    setup_s = time.perf_counter() - t0
    checker = FclChecker(robot)
    t0 = time.perf_counter()
    rrt_connect(
        robot, probs[0].q_start, probs[0].goals, probs[0].obstacles, SAFETY_M
    )  # compile or load the cache
    compile_s = time.perf_counter() - t0
    fast_rows, ompl_rows = [], []
    for p in probs:
        fast_rows.append(_compiled(db, p, checker, SEED + p.index))
        ompl_rows.append(_ompl(db, p, checker, SEED + p.index))
    independent = FclChecker(robot)

    def contacts(rows: list[tuple[bool, float, np.ndarray | None]]) -> list[bool]:
        out = []
        for p, (ok, _, path) in zip(probs, rows, strict=True):
            if ok and path is not None:
                c = path_contacts(robot, path, p.obstacles, independent)
                out.append(c.obstacle or c.self_or_plane)
        return out

    # A verified path proves a problem feasible; where neither planner found one in the budget,
    # OMPL gets FEASIBILITY_S more.
    feasible = [
        f[0] or o[0] or _ompl(db, p, checker, SEED + 1000 + p.index, FEASIBILITY_S)[0]
        for p, f, o in zip(probs, fast_rows, ompl_rows, strict=True)
    ]
    metrics = _summary("", fast_rows, contacts(fast_rows), feasible)
    metrics.update(_summary("ompl_", ompl_rows, contacts(ompl_rows), feasible))
    metrics.update(problems=count, feasible_problems=int(sum(feasible)), feasibility_budget_ms=FEASIBILITY_S * 1e3, budget_ms=BUDGET_S * 1e3, safety_m=SAFETY_M, goals_per_problem=N_GOALS,
                   setup_s=setup_s, compile_s=compile_s)  # fmt: skip
    return {"suite": "fallback", "metrics": metrics}


def main() -> None:
    """Print the metrics."""
    print(run())


if __name__ == "__main__":
    main()
