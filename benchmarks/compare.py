"""The paper's comparison (section V-B, Table I) reproduced side by side: OMRM against Trac-IK, PRM*, RRT*.

The problem, per scenario ``paper-sim-1`` .. ``paper-sim-5`` (as in Table I): the robot is at
the scenario's start configuration (tool at x0 = (0.42, 0.10, 0.26) m, gripper down); find a
configuration whose tool reaches the goal position (below the 0.3 x 0.1 x 0.1 m box) without
collision. Every method runs ``runs`` times per scenario.

Methods:

- ``omrm``: :func:`planner.omrm.reconfigure` as the project runs it (default options, the
  scenario's safety distance: refinement and transition check on);
- ``omrm_literal``: :func:`planner.omrm.reconfigure_literal`, Algorithm 1 as written;
- ``trac_ik``: :class:`benchmarks.baselines.trac_ik.TracIK`, goal position with the start
  orientation, seeded with the start, obstacles ignored (as in the paper);
- ``prm_star``, ``rrt_star``: :func:`benchmarks.baselines.sampling.solve_joint_space` in joint
  space (bounds = joint limits +-2 pi), our collision model with the safety distance as
  validity and motion checks, ``PathLengthOptimizationObjective``, a ``budget_s`` (500 ms)
  solve; the goal is the set of the ``goal_count`` (10) free database candidates for the goal
  nearest the start (RMSE; theta6 kept);
- ``rrt_connect``: the project's fallback wrapper :func:`planner.fallback.plan_joint_path`
  (RRT-Connect, path simplification, every segment verified) to the same goal set;
- ``prm_star_random_goals``, ``rrt_star_random_goals``: as above, but 10 free candidates drawn
  at random from all the candidates for the goal (a position-only goal as MoveIt samples it
  by IK), to show how much of the planners' joint change is the goal set's.

Times are wall times of the whole call (goal set included for the planners). The time to the
first solution is measured by a separate solve of the same problem that stops at the first
exact solution (the ompl 2.0.1 bindings reject a Python intermediate-solution callback).

Scoring (one definition for every method): joint change = mean over the six joints of
|theta_final - theta_start| (:func:`benchmarks.baselines.joint_change`); path length = sum of the
joint-space segment lengths (the straight motion start -> final for OMRM and Trac-IK);
collisions = runs whose motion touches the box (FCL distance < 0, safety distance 0),
checked independently with a fresh :class:`FclChecker` on samples at most 1 cm of capsule
motion apart along the straight motion start -> final or along the planned path, final
configuration included; self/table contacts (``motion_free`` without obstacles) are counted
apart; success = a configuration within zeta (1 cm) of the goal was returned; valid = success
without any contact.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import itertools
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.baselines import INSTALL_HINT, joint_change, missing_dependency, path_length
from planner import omrm
from planner.collision import FREE, FclChecker, ObstacleSet, classify, motion_free, motion_samples
from planner.kinematics import tool_position
from planner.robot import RobotModel

SCENARIOS = tuple(f"paper-sim-{i}" for i in range(1, 6))
METHODS = (
    "omrm",
    "omrm_literal",
    "trac_ik",
    "prm_star",
    "rrt_star",
    "rrt_connect",
    "prm_star_random_goals",
    "rrt_star_random_goals",
)
MAIN_METHODS = METHODS[:6]
PLANNER_METHODS = ("prm_star", "rrt_star", "rrt_connect", "prm_star_random_goals", "rrt_star_random_goals")
NEEDS = {
    "trac_ik": "trac_ik",
    "prm_star": "ompl",
    "rrt_star": "ompl",
    "rrt_connect": "ompl",
    "prm_star_random_goals": "ompl",
    "rrt_star_random_goals": "ompl",
}
BUDGET_S = 0.5
QUICK_BUDGET_S = 0.1
GOAL_COUNT = 10
CHECK_STEP_M = 0.01  # [m] spacing of the independent collision check along motions
MOTION_STEP_M = 0.01  # [m] spacing of the planners' motion validator (motion_free)
WARMUP_RUN = 1_000_000  # run index of the untimed warm-up call
TIE_RAD = 0.005  # [rad] joint changes closer than this count as a tie in the targets

# Table I and Table II of the paper (UR5e in MoveIt, i9-12900K; 5 scenarios x 10 runs).
PAPER = {
    "source": "Table I and Table II, section V-B (i9-12900K, MoveIt; 5 scenarios x 10 runs)",
    "methods": {
        "omrm": {"time_ms_mean": 7.415, "time_ms_std": 1.689, "joint_change_rad_mean": 0.533,
                 "joint_change_rad_std": 0.165, "collisions": 0},
        "trac_ik": {"time_ms_mean": 0.107, "time_ms_std": 0.072, "joint_change_rad_mean": 1.435,
                    "joint_change_rad_std": 0.436, "collisions": 28},
        "prm_star": {"time_ms_mean": 500.0, "first_solution_ms_mean": 46.522, "joint_change_rad_mean": 0.728,
                     "joint_change_rad_std": 0.475, "collisions": 0},
        "rrt_star": {"time_ms_mean": 500.0, "first_solution_ms_mean": 36.150, "joint_change_rad_mean": 0.817,
                     "joint_change_rad_std": 0.544, "collisions": 0},
    },
    "omrm_stages_ms": {"lookup": 1.820, "rmse": 1.133, "rank": 0.178, "collision": 4.284, "total": 7.415},
}  # fmt: skip


def label(method: str, budget_s: float = BUDGET_S, goal_count: int = GOAL_COUNT) -> str:
    """Human-readable name of a method for the report."""
    ms = f"{budget_s * 1e3:.0f} ms"
    return {
        "omrm": "OMRM (project: refinement + transition check)",
        "omrm_literal": "OMRM literal (Algorithm 1 as written)",
        "trac_ik": "Trac-IK (start orientation, no obstacles)",
        "prm_star": f"PRM* ({ms}, {goal_count} nearest goals)",
        "rrt_star": f"RRT* ({ms}, {goal_count} nearest goals)",
        "rrt_connect": f"RRT-Connect + simplification ({goal_count} nearest goals)",
        "prm_star_random_goals": f"PRM* ({ms}, {goal_count} random goals)",
        "rrt_star_random_goals": f"RRT* ({ms}, {goal_count} random goals)",
    }[method]


# --- scoring ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Contacts:
    """Real contacts (safety distance 0) along a joint path."""

    obstacle: bool  # a capsule overlaps an obstacle (FCL distance < 0)
    self_or_plane: bool  # two capsules overlap, or one reaches below the mounting plane
    first_obstacle_t: float | None = None  # path parameter in [0, segments] of the first obstacle hit


def path_contacts(
    robot: RobotModel,
    path: object,
    obstacles: ObstacleSet | Iterable[Any],
    checker: FclChecker,
    max_step_m: float = CHECK_STEP_M,
) -> Contacts:
    """Check a piecewise-straight joint path (M, 6) for contact, the last state included.

    Samples every segment so that no capsule point moves more than ``max_step_m`` between
    samples (:func:`planner.collision.motion_samples`). Obstacles: the conservative layer
    skips samples it proves free at safety 0, FCL decides every other one
    (``is_free(q, obstacles, 0, self_check=False)``). Self and table contacts:
    :func:`planner.collision.motion_free` with no obstacles at safety 0.
    """
    P = np.asarray(path, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] < 1:
        raise ValueError(f"path must have shape (M, 6), M >= 1; got {P.shape}")
    ob = ObstacleSet.from_obstacles(obstacles)
    none = ObstacleSet.from_obstacles([])
    if P.shape[0] == 1:
        P = np.vstack([P, P])
    hit_t: float | None = None
    self_hit = False
    for seg, (a, b) in enumerate(itertools.pairwise(P)):
        if hit_t is None:
            ts = motion_samples(robot, a, b, max_step_m)
            Q = a + ts[:, None] * (b - a)
            status = classify(robot, Q, ob, 0.0)
            for i in np.flatnonzero(status != FREE):
                if not checker.is_free(Q[i], ob, 0.0, self_check=False):
                    hit_t = seg + float(ts[i])
                    break
        if not self_hit:
            self_hit = not motion_free(robot, a, b, none, 0.0, max_step_m, checker)[0]
    return Contacts(hit_t is not None, self_hit, hit_t)


@dataclass
class Record:
    """One run of one method on one scenario."""

    method: str
    scenario: str
    run: int
    ok: bool
    time_ms: float
    q_final: np.ndarray | None = None
    path: np.ndarray | None = None
    first_solution_ms: float | None = None
    reason: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    joint_change: float = math.nan
    path_length: float = math.nan
    position_error: float = math.nan
    contact_obstacle: bool = False
    contact_self: bool = False


def score(
    record: Record,
    robot: RobotModel,
    q_start: np.ndarray,
    goal: np.ndarray,
    obstacles: ObstacleSet,
    checker: FclChecker,
    zeta: float,
) -> Record:
    """Fill in the metrics of a record from its final configuration and path (same rules for all)."""
    if record.q_final is None:
        record.ok = False
        return record
    q = np.asarray(record.q_final, dtype=np.float64)
    path = record.path if record.path is not None else np.stack([q_start, q])
    record.joint_change = joint_change(q_start, q)
    record.path_length = path_length(path)
    record.position_error = float(np.linalg.norm(tool_position(robot, q)[0] - goal))
    c = path_contacts(robot, path, obstacles, checker)
    record.contact_obstacle, record.contact_self = c.obstacle, c.self_or_plane
    record.ok = record.ok and record.position_error <= zeta + 1e-9
    return record


# --- the methods ----------------------------------------------------------------------------


@dataclass
class Problem:
    name: str
    index: int
    q_start: np.ndarray
    goal: np.ndarray
    obstacles: ObstacleSet
    safety: float


Runner = Callable[[Problem, int], Record]


def _omrm_runner(db: Any, literal: bool) -> Runner:
    fn = omrm.reconfigure_literal if literal else omrm.reconfigure
    name = "omrm_literal" if literal else "omrm"

    def run_once(p: Problem, run: int) -> Record:
        opts = omrm.OMRMOptions(safety_distance=p.safety)
        t0 = time.perf_counter()
        res = fn(db, p.q_start, p.goal, p.obstacles, opts)
        ms = (time.perf_counter() - t0) * 1e3
        return Record(
            name,
            p.name,
            run,
            bool(res.ok),
            ms,
            q_final=res.q,
            reason=res.reason,
            extra={"stages_ms": dict(res.timings_ms), "checked": res.checked, "candidates": res.candidates},
        )

    return run_once


def _trac_ik_runner(robot: RobotModel) -> Runner:
    from benchmarks.baselines.trac_ik import TracIK

    ik = TracIK(robot)

    def run_once(p: Problem, run: int) -> Record:
        t0 = time.perf_counter()
        res = ik.solve(p.q_start, p.goal, p.obstacles)
        ms = (time.perf_counter() - t0) * 1e3
        return Record("trac_ik", p.name, run, res.ok, ms, q_final=res.q, reason=res.reason)

    return run_once


def _planner_runner(db: Any, method: str, budget_s: float, goal_count: int, seed: int) -> Runner:
    from benchmarks.baselines import sampling as S

    planner = method.removesuffix("_random_goals")
    order = "random" if method.endswith("_random_goals") else "nearest"
    robot = db.robot
    bounds = {"lower": robot.lower, "upper": robot.upper}

    def rrt_connect(
        p: Problem, run: int, goals: np.ndarray, validity: Any, motion: Any, extra: dict
    ) -> Record:
        """The project's fallback wrapper (RRT-Connect, simplification, segments verified)."""
        from planner import fallback

        def check(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(motion(a, b))

        common = {"time_limit_s": budget_s, "motion_check": check, **bounds}
        first = fallback.plan_joint_path(p.q_start, goals, validity, simplify=False, **common)
        t1 = time.perf_counter()
        res = fallback.plan_joint_path(p.q_start, goals, validity, simplify=True, **common)
        ms = extra["goal_ms"] + (time.perf_counter() - t1) * 1e3
        extra["states"] = None if res.path is None else len(res.path)
        return Record(
            method,
            p.name,
            run,
            res.ok,
            ms,
            q_final=None if res.goal is None else np.asarray(res.goal),
            path=res.path,
            first_solution_ms=extra["goal_ms"] + first.time_ms if first.ok else None,
            reason=res.reason,
            extra=extra,
        )

    def optimal(p: Problem, run: int, goals: np.ndarray, validity: Any, motion: Any, extra: dict) -> Record:
        """PRM* / RRT*: a first-solution solve, then the budgeted solve."""
        common = {"planner": planner, "time_limit_s": budget_s, **bounds}
        first = S.solve_joint_space(p.q_start, goals, validity, motion, stop_at_first=True, **common)
        before_v, before_m = validity.stats.calls, motion.stats.calls
        t1 = time.perf_counter()
        res = S.solve_joint_space(p.q_start, goals, validity, motion, **common)
        ms = extra["goal_ms"] + (time.perf_counter() - t1) * 1e3
        extra.update(res.stats)
        extra.update(
            solve_ms=res.solve_ms,
            state_checks=validity.stats.calls - before_v,
            motion_checks=motion.stats.calls - before_m,
            goal_index=res.goal_index,
            states=None if res.path is None else len(res.path),
        )
        return Record(
            method,
            p.name,
            run,
            res.ok,
            ms,
            q_final=None if res.path is None else res.path[-1],
            path=res.path,
            first_solution_ms=extra["goal_ms"] + first.time_ms if first.ok else None,
            reason=res.reason,
            extra=extra,
        )

    def run_once(p: Problem, run: int) -> Record:
        t0 = time.perf_counter()
        validity = S.StateValidity(robot, p.obstacles, p.safety)
        rng = np.random.default_rng([seed, p.index, run])
        goals = S.goal_configurations(db, p.q_start, p.goal, validity, count=goal_count, order=order, rng=rng)
        goal_ms = (time.perf_counter() - t0) * 1e3
        extra: dict[str, Any] = {"goals": int(goals.shape[0]), "goal_ms": goal_ms, "goal_order": order}
        if goals.shape[0] == 0:
            return Record(
                method, p.name, run, False, goal_ms, reason="no free goal configuration", extra=extra
            )
        motion = S.MotionValidity(validity, MOTION_STEP_M)
        body = rrt_connect if planner == "rrt_connect" else optimal
        return body(p, run, goals, validity, motion, extra)

    return run_once


# --- aggregation and report --------------------------------------------------------------------


def _mean(values: Sequence[float]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def _std(values: Sequence[float]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.std(v)) if v else None


def summarize(records: Sequence[Record]) -> dict[str, Any]:
    """Aggregate the runs of one method (means and population standard deviations)."""
    ok = [r for r in records if r.ok]
    solved = [r for r in records if r.q_final is not None]
    out: dict[str, Any] = {
        "runs": len(records),
        "time_ms_mean": _mean([r.time_ms for r in records]),
        "time_ms_std": _std([r.time_ms for r in records]),
        "time_ms_median": float(np.median([r.time_ms for r in records])) if records else None,
        "time_ms_max": max((r.time_ms for r in records), default=None),
        "first_solution_ms_mean": _mean(
            [r.first_solution_ms for r in records if r.first_solution_ms is not None]
        ),
        "joint_change_rad_mean": _mean([r.joint_change for r in solved]),
        "joint_change_rad_std": _std([r.joint_change for r in solved]),
        "joint_path_length_rad_mean": _mean([r.path_length for r in solved]),
        "collisions": sum(r.contact_obstacle for r in solved),
        "self_or_plane_collisions": sum(r.contact_self for r in solved),
        "success_rate": len(ok) / len(records) if records else None,
        "valid_rate": (sum(1 for r in ok if not (r.contact_obstacle or r.contact_self)) / len(records))
        if records
        else None,
        "position_error_m_mean": _mean([r.position_error for r in solved]),
        "failures": sorted({r.reason for r in records if not r.ok and r.reason}),
    }
    stage_records = [r.extra["stages_ms"] for r in records if "stages_ms" in r.extra]
    if stage_records:
        out["stages_ms_mean"] = {k: _mean([s[k] for s in stage_records]) for k in stage_records[0]}
        out["candidates_checked_mean"] = _mean([r.extra["checked"] for r in records])
    for key in ("goal_ms", "solve_ms", "state_checks", "motion_checks", "milestones", "iterations", "states"):
        vals = [r.extra[key] for r in records if r.extra.get(key) is not None]
        if vals:
            out[f"{key}_mean"] = _mean(vals)
    if records and "goal_order" in records[0].extra:
        out["goal_order"] = records[0].extra["goal_order"]
    per: dict[str, Any] = {}
    for name in dict.fromkeys(r.scenario for r in records):
        rs = [r for r in records if r.scenario == name]
        sv = [r for r in rs if r.q_final is not None]
        per[name] = {
            "time_ms_mean": _mean([r.time_ms for r in rs]),
            "joint_change_rad_mean": _mean([r.joint_change for r in sv]),
            "collisions": sum(r.contact_obstacle for r in sv),
            "success_rate": sum(r.ok for r in rs) / len(rs),
        }
    out["per_scenario"] = per
    return out


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for dist in ("numpy", "numba", "python-fcl", "ompl", "pytracik"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def machine() -> dict[str, Any]:
    """CPU model, cores, Python and library versions, date."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count() or 0
    versions = _versions()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "numpy": versions["numpy"],
        "ompl": versions["ompl"],
        "pytracik": versions["pytracik"],
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


def validity_cost(db: Any, problems: Sequence[Problem], states: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Cost per state [us] of the two validity checks on the same states, and their agreement.

    Half of the states are uniform within the joint limits, half are goal candidates and
    start configurations perturbed by up to 0.3 rad (near the box, where it matters).
    """
    from benchmarks.baselines.sampling import StateValidity, nearest_equivalents

    robot = db.robot
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"states": 0, "disagreements": 0}
    layered_s = fcl_s = 0.0
    fcl_calls = 0
    for p in problems:
        cands = db.query(p.goal)
        near = nearest_equivalents(np.asarray(cands.q), p.q_start, robot.lower, robot.upper)
        near = near[np.isfinite(near[:, 0])]
        if len(near) == 0:
            near = p.q_start[None]
        n = max(1, states // (2 * len(problems)))
        Q = np.concatenate(
            [
                rng.uniform(robot.lower, robot.upper, (n, robot.n_joints)),
                near[rng.integers(0, len(near), n)] + rng.uniform(-0.3, 0.3, (n, robot.n_joints)),
            ]
        )
        Q = np.clip(Q, robot.lower, robot.upper)
        layered = StateValidity(robot, p.obstacles, p.safety, mode="layered")
        fcl = StateValidity(robot, p.obstacles, p.safety, mode="fcl")
        layered(Q[0])
        fcl(Q[0])
        t0 = time.perf_counter()
        a = [layered(q) for q in Q]
        layered_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        b = [fcl(q) for q in Q]
        fcl_s += time.perf_counter() - t0
        out["states"] += len(Q)
        out["disagreements"] += int(np.sum(np.array(a) != np.array(b)))
        fcl_calls += layered.stats.fcl
    out["layered_us"] = layered_s / out["states"] * 1e6
    out["fcl_us"] = fcl_s / out["states"] * 1e6
    out["layered_fcl_share"] = fcl_calls / out["states"]
    return out


def _fmt(v: float | None, digits: int = 3) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _pm(m: float | None, s: float | None, digits: int = 3) -> str:
    return "–" if m is None else f"{m:.{digits}f} ± {_fmt(s, digits)}"


def render_markdown(result: dict[str, Any]) -> str:
    """The report written to ``benchmarks/RESULTS.md``."""
    m = result["machine"]
    cfg = result["config"]
    v = m["versions"]
    lines = [
        "# OMRM against Trac-IK, PRM*, RRT* and RRT-Connect (the paper's Table I, reproduced)",
        "",
        f"Generated by `hybrid-planner bench compare` (benchmarks/compare.py) on {m['date']}: "
        f"{len(cfg['scenarios'])} scenarios ({', '.join(cfg['scenarios'])}) x {cfg['runs']} runs per method, "
        f"planner budget {cfg['budget_s'] * 1e3:.0f} ms, wall time {result['wall_s']:.0f} s.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable, shared), Python {m['python']}, "
        f"numpy {v.get('numpy')}, numba {v.get('numba')}, python-fcl {v.get('python-fcl')}, "
        f"ompl {v.get('ompl')}, pytracik {v.get('pytracik')}. Database: {cfg['database']}.",
        "",
        "## Ours",
        "",
        "| method | time ms mean ± std | time ms median | first solution ms | joint change rad mean ± std "
        "| path length rad | collisions | success (valid) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    methods = result["methods"]
    for key in MAIN_METHODS:
        s = methods.get(key)
        if s is None:
            continue
        if "skipped" in s:
            lines.append(f"| {key} | skipped: {s['skipped']} | | | | | | |")
            continue
        first = _fmt(s["first_solution_ms_mean"], 1) if key in PLANNER_METHODS else "–"
        coll = f"{s['collisions']} / {s['runs']}"
        if s["self_or_plane_collisions"]:
            coll += f" (+{s['self_or_plane_collisions']} self/table)"
        digits = 2 if s["time_ms_mean"] < 100 else 1
        lines.append(
            f"| {s['label']} | {_pm(s['time_ms_mean'], s['time_ms_std'], digits)} | {_fmt(s['time_ms_median'], digits)} "
            f"| {first} | {_pm(s['joint_change_rad_mean'], s['joint_change_rad_std'])} "
            f"| {_fmt(s['joint_path_length_rad_mean'])} | {coll} "
            f"| {100 * s['success_rate']:.0f} % ({100 * s['valid_rate']:.0f} %) |"
        )
    paper = result["paper"]["methods"]
    lines += [
        "",
        "## The paper's Table I (for reference)",
        "",
        "| method | solution time ms | first solution ms | joint change rad | env. collisions |",
        "|---|---|---|---|---|",
    ]
    for key, name in (("omrm", "OMRM"), ("trac_ik", "Trac-IK"), ("prm_star", "PRM*"), ("rrt_star", "RRT*")):
        p = paper[key]
        t_paper = (
            _pm(p["time_ms_mean"], p["time_ms_std"])
            if "time_ms_std" in p
            else f"{p['time_ms_mean']:.3f} (fixed)"
        )
        lines.append(
            f"| {name} | {t_paper} | {_fmt(p.get('first_solution_ms_mean'))} "
            f"| {_pm(p['joint_change_rad_mean'], p['joint_change_rad_std'])} | {p['collisions']} / 50 |"
        )
    extra = [k for k in METHODS if k not in MAIN_METHODS and k in methods and "skipped" not in methods[k]]
    if extra:
        lines += [
            "",
            "## How much of the planners' joint change is the goal set's",
            "",
            "Same planners, but the 10 goal configurations are drawn at random from all the free database "
            "candidates for the goal (a position-only goal sampled the way MoveIt samples it, by IK from "
            "random seeds), instead of the 10 nearest the start.",
            "",
            "| method | time ms mean ± std | time ms median | first solution ms | joint change rad mean ± std "
            "| path length rad | collisions | success (valid) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for key in extra:
            s = methods[key]
            lines.append(
                f"| {s['label']} | {_pm(s['time_ms_mean'], s['time_ms_std'], 1)} | {_fmt(s['time_ms_median'], 1)} "
                f"| {_fmt(s['first_solution_ms_mean'], 1)} "
                f"| {_pm(s['joint_change_rad_mean'], s['joint_change_rad_std'])} "
                f"| {_fmt(s['joint_path_length_rad_mean'])} | {s['collisions']} / {s['runs']} "
                f"| {100 * s['success_rate']:.0f} % ({100 * s['valid_rate']:.0f} %) |"
            )
    om = methods.get("omrm", {})
    if "stages_ms_mean" in om:
        st = om["stages_ms_mean"]
        ps = result["paper"]["omrm_stages_ms"]
        lit = methods.get("omrm_literal", {}).get("stages_ms_mean", {})
        lines += [
            "",
            "## OMRM stages against the paper's Table II [ms]",
            "",
            "| stage | paper | OMRM (project) | OMRM literal |",
            "|---|---|---|---|",
        ]
        for k in ("lookup", "rmse", "rank", "collision", "refine", "transition", "total"):
            lines.append(f"| {k} | {_fmt(ps.get(k))} | {_fmt(st.get(k))} | {_fmt(lit.get(k))} |")
    lines += ["", "## Per scenario (time ms / joint change rad / collisions)", ""]
    shown = [k for k in METHODS if k in methods and "skipped" not in methods[k]]
    lines.append("| scenario | " + " | ".join(shown) + " |")
    lines.append("|---|" + "---|" * len(shown))
    for sc in cfg["scenarios"]:
        cells = []
        for k in shown:
            ps_ = methods[k]["per_scenario"].get(sc)
            cells.append(
                "–"
                if ps_ is None
                else f"{_fmt(ps_['time_ms_mean'], 1)} / {_fmt(ps_['joint_change_rad_mean'])} / {ps_['collisions']}"
            )
        lines.append(f"| {sc} | " + " | ".join(cells) + " |")
    t = result["targets"]
    lines += ["", "## Targets", ""]
    for name, value in t.items():
        lines.append(f"- {name}: {value}")
    vc = result.get("validity_check")
    if vc:
        lines += [
            "",
            "## Validity check of the planners",
            "",
            f"Layered (conservative layer, FCL only for the ambiguous {100 * vc['layered_fcl_share']:.1f} %): "
            f"{vc['layered_us']:.1f} us per state; FCL on every state: {vc['fcl_us']:.1f} us per state; "
            f"{vc['disagreements']} disagreements on {vc['states']} states (uniform in the limits, and near the "
            "goal candidates). The planners use the layered check; motions are checked by `motion_free` "
            f"(samples at most {MOTION_STEP_M * 100:.0f} cm of capsule motion apart).",
        ]
    lines += ["", "## Reading the numbers", ""]
    lines += [f"- {d}" for d in READING]
    lines += ["", "## Definitions", ""]
    lines += [f"- {d}" for d in result["definitions"]]
    skipped = [f"{k}: {s['skipped']}" for k, s in methods.items() if "skipped" in s]
    if skipped:
        lines += ["", "## Skipped", ""] + [f"- {s}" for s in skipped]
    return "\n".join(lines) + "\n"


DEFINITIONS = (
    "Problem (Table I): from the scenario's start configuration (tool at x0, gripper down) to any "
    "configuration whose tool point is within zeta = 1 cm of the goal below the box, with the scenario's "
    "safety distance (2 cm).",
    "time: wall time of one call; for the planners it includes choosing the goal configurations "
    "from the database (a few ms) and the 500 ms solve.",
    "first solution: a separate solve of the same problem that returns at the planner's first exact "
    "solution (objective cost threshold +inf for PRM*/RRT*; RRT-Connect without simplification); "
    "the bindings' intermediate-solution callback does not accept Python callables.",
    "joint change: mean over the six joints of |theta_final - theta_start| [rad], the same function "
    "for every method (benchmarks.baselines.joint_change).",
    "path length: sum of the joint-space segment lengths [rad]; for OMRM and Trac-IK the straight "
    "motion start -> final.",
    "collisions: runs in which the box is touched (FCL distance < 0, safety distance 0) on samples at "
    "most 1 cm of capsule motion apart along the straight joint motion start -> final (OMRM, Trac-IK) "
    "or along the planned path, final configuration included; a fresh FclChecker, independent of the "
    "planners' own checks. Self/table contacts are counted apart.",
    "success: a configuration within zeta of the goal was returned; valid: success and no contact.",
    "Planners: joint space, bounds = joint limits +-2 pi (theta1 starts 0.05 rad below pi; +-pi would "
    "cut off the goal configurations nearest the start); validity = collision model with the safety "
    "distance; goal = 10 free database candidates for the goal (nearest by RMSE, theta6 from the start); "
    "PathLengthOptimizationObjective; PRM*/RRT* paths as returned (not simplified).",
)


READING = (
    "With the nearest goal set, PRM*, RRT* and RRT-Connect end in one of the 10 free candidates OMRM "
    "ranks first, so their joint change is close to OMRM's literal answer (the first of them: the "
    "lowest RMSE; a later one may have a slightly lower mean |change|). "
    "They come out below the project's OMRM where it skips a candidate whose straight transition "
    "collides (a planner goes around the box instead) or where its refinement moves the tool onto the "
    "goal for a little more joint motion. Under this goal set OMRM can win on time, not on joint change.",
    "With random goals (the second table) the planners' joint change is what the goal sampling gives "
    "them: closer to how MoveIt plans to a position-only goal (goal states sampled by IK), which is "
    "most likely what the paper's planners saw (the paper does not say).",
    "Trac-IK keeps the start orientation (gripper down) and ignores the box above the goal, so its "
    "wrist and gripper end up where the box is (see its collisions); with the same seed every run "
    "of a scenario gives the same answer.",
    "Trac-IK runs its KDL and NLopt solvers on two threads per call; on a loaded shared 2-core "
    "machine their scheduling, not the solve, sets the mean time (compare the median).",
    "The planners call our collision model from Python (state and motion callbacks), so they "
    "build far smaller roadmaps and trees in 500 ms than MoveIt's C++ checks would; see the "
    "validity-check costs below and the JSON's milestones/iterations.",
)


def _targets(methods: dict[str, Any], budget_s: float) -> dict[str, Any]:
    out: dict[str, Any] = {}
    om = methods.get("omrm")
    if om is None or "skipped" in om:
        return out
    out["omrm collisions = 0"] = (
        f"{'yes' if om['collisions'] == 0 else 'no'} ({om['collisions']} of {om['runs']})"
    )
    for key in ("prm_star", "rrt_star", "prm_star_random_goals", "rrt_star_random_goals"):
        s = methods.get(key)
        if s is None or "skipped" in s or s["joint_change_rad_mean"] is None:
            continue
        a, b = om["joint_change_rad_mean"], s["joint_change_rad_mean"]
        verdict = "tie (within 0.005 rad)" if abs(a - b) < TIE_RAD else ("yes" if a < b else "no")
        diffs = [
            v["joint_change_rad_mean"] - s["per_scenario"][sc]["joint_change_rad_mean"]
            for sc, v in om["per_scenario"].items()
            if v["joint_change_rad_mean"] is not None
            and s["per_scenario"].get(sc, {}).get("joint_change_rad_mean") is not None
        ]
        lower = sum(d < -TIE_RAD for d in diffs)
        higher = sum(d > TIE_RAD for d in diffs)
        out[f"omrm joint change below {key}"] = (
            f"{verdict} ({a:.4f} vs {b:.4f} rad; per scenario lower in {lower}, tie in "
            f"{len(diffs) - lower - higher}, higher in {higher} of {len(diffs)})"
        )
    ratio = budget_s * 1e3 / om["time_ms_mean"]
    out["omrm time >= 100x below the planners' budget"] = (
        f"{'yes' if ratio >= 100 else 'no'} (mean {om['time_ms_mean']:.2f} ms, max {om['time_ms_max']:.2f} ms: {ratio:.0f}x below {budget_s * 1e3:.0f} ms)"
    )
    tk = methods.get("trac_ik")
    if tk is not None and "skipped" not in tk:
        out["trac_ik collides"] = f"{tk['collisions']} of {tk['runs']} runs"
    return out


def _problems(names: Sequence[str]) -> list[Problem]:
    from planner.scenarios import load_scenario

    out = []
    for i, name in enumerate(names):
        sc = load_scenario(name)
        if sc.start_q is None:
            raise ValueError(f"scenario {name} must give start_q for the comparison")
        out.append(
            Problem(
                name,
                i,
                np.array(sc.start_q, dtype=np.float64),
                np.array(sc.goal, dtype=np.float64),
                ObstacleSet.from_obstacles(sc.obstacles_at(0.0)),
                float(sc.safety_distance),
            )
        )
    return out


def _log(msg: str) -> None:
    print(f"bench compare: {msg}", file=sys.stderr, flush=True)


def run(
    quick: bool = False,
    runs: int = 10,
    markdown: str | None = None,
    *,
    database: Any = None,
    scenarios: Sequence[str] | None = None,
    methods: Sequence[str] | None = None,
    budget_s: float | None = None,
    goal_count: int = GOAL_COUNT,
    seed: int = 0,
    warmup: bool = True,
) -> dict:
    """Run the comparison and return the JSON-ready result.

    Args:
        quick: smoke run: at most 2 runs and a 100 ms planner budget.
        runs: runs per scenario and method.
        markdown: write the report table here (e.g. ``benchmarks/RESULTS.md``).
        database: a configuration database (default: :func:`planner.database.ensure_database`).
        scenarios: scenario names (default: ``paper-sim-1`` .. ``paper-sim-5``).
        methods: subset of :data:`METHODS` (default: all).
        budget_s: planner budget [s] (default 0.5, quick 0.1).
        goal_count: goal configurations handed to the planners.
        seed: seed of the random goal sets.
        warmup: one untimed run of every method first (numba caches, FCL objects, Trac-IK).

    Returns:
        ``{"suite": "compare", "methods": {...}, "machine": {...}, "paper": {...}, ...}``.
    """
    t_start = time.perf_counter()
    if quick:
        runs = min(int(runs), 2)
    if not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
    budget = float(budget_s if budget_s is not None else (QUICK_BUDGET_S if quick else BUDGET_S))
    chosen = tuple(methods) if methods is not None else METHODS
    unknown = [m for m in chosen if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; choose from {', '.join(METHODS)}")
    names = tuple(scenarios) if scenarios is not None else SCENARIOS

    t_db = time.perf_counter()
    if database is None:
        from planner.database import ensure_database

        database = ensure_database("ur5e", progress=False)
    db_s = time.perf_counter() - t_db
    robot = database.robot
    problems = _problems(names)

    results: dict[str, Any] = {}
    runners: dict[str, Runner] = {}
    for m in chosen:
        dep = NEEDS.get(m)
        reason = missing_dependency(dep) if dep else None
        if reason is not None:
            _log(f"skipping {m}: {reason}")
            results[m] = {"skipped": reason, "install": INSTALL_HINT}
            continue
        if m in ("omrm", "omrm_literal"):
            runners[m] = _omrm_runner(database, m == "omrm_literal")
        elif m == "trac_ik":
            runners[m] = _trac_ik_runner(robot)
        else:
            runners[m] = _planner_runner(database, m, budget, goal_count, seed)

    if warmup and problems:  # compile / load numba kernels, build FCL objects; not recorded
        if any(m in ("omrm", "omrm_literal") for m in runners):
            omrm.warm_up(database)  # every kernel a query can reach, not only problem 0's
        for m, fn in runners.items():
            if m not in PLANNER_METHODS:
                fn(problems[0], WARMUP_RUN)
        if any(m in PLANNER_METHODS for m in runners):
            _planner_runner(database, "rrt_star", min(budget, 0.02), goal_count, seed)(
                problems[0], WARMUP_RUN
            )

    checker = FclChecker(robot)  # independent of the methods' own checkers
    zeta = float(getattr(database, "tolerance", 0.01))
    records: dict[str, list[Record]] = {m: [] for m in runners}
    for p in problems:
        t_sc = time.perf_counter()
        for m, fn in runners.items():
            for r in range(runs):
                rec = fn(p, r)
                records[m].append(score(rec, robot, p.q_start, p.goal, p.obstacles, checker, zeta))
        _log(f"{p.name}: {len(runners)} methods x {runs} runs in {time.perf_counter() - t_sc:.1f} s")
    for m in runners:
        results[m] = summarize(records[m])
        results[m]["label"] = label(m, budget, goal_count)
    ordered = {m: results[m] for m in chosen if m in results}

    out: dict[str, Any] = {
        "suite": "compare",
        "methods": ordered,
        "machine": machine(),
        "paper": PAPER,
        "config": {
            "scenarios": list(names),
            "runs": runs,
            "budget_s": budget,
            "goal_count": goal_count,
            "quick": quick,
            "database": f"eta {database.header.step_deg:g} deg, zeta {database.header.cell_m * 100:g} cm, "
            f"{len(database):,} configurations",
            "database_load_s": db_s,
            "check_step_m": CHECK_STEP_M,
            "motion_step_m": MOTION_STEP_M,
        },
        "definitions": list(DEFINITIONS),
    }
    out["targets"] = _targets(ordered, budget)
    if any(m in PLANNER_METHODS for m in runners):
        out["validity_check"] = validity_cost(database, problems, states=200 if quick else 1000)
    out["wall_s"] = time.perf_counter() - t_start
    if markdown:
        path = Path(markdown)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(render_markdown(out))
    return out


def main() -> None:
    """Print the quick comparison."""
    import json

    print(json.dumps(run(quick=True), indent=2, default=float))


if __name__ == "__main__":
    main()
