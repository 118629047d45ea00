"""Run a scenario through the hybrid planner and check the result independently."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from planner.database import ConfigurationDatabase, ensure_database
from planner.hybrid import HybridOptions, HybridPlanner, PlanResult, workspace_grid
from planner.robot import load_robot
from planner.safety.separation import params_from_robot
from planner.scenarios.catalog import load_scenario
from planner.scenarios.schema import Scenario
from planner.scenarios.verify import SeparationCheck, Verification, separation_check, verify_trajectory


def planner_for(
    scenario: Scenario, database: ConfigurationDatabase, options: HybridOptions | None = None
) -> HybridPlanner:
    """The hybrid planner set up as the scenario says (grid placement, safety distance)."""
    robot = database.robot
    grid = workspace_grid(robot, scenario.grid.cell, scenario.grid.origin, scenario.grid.shape)
    base = options or HybridOptions()
    opts = replace(
        base,
        safety_distance=scenario.safety_distance,
        omrm=replace(base.omrm, safety_distance=scenario.safety_distance),
    )
    return HybridPlanner(robot, database, grid, opts)


@dataclass(frozen=True)
class ScenarioRun:
    """One executed scenario: its summary metrics, the planner's result and both
    independent checks (their per-tick arrays are aligned with ``result.times``)."""

    summary: dict
    result: PlanResult
    check: Verification
    separation: SeparationCheck


def run_scenario(
    scenario: Scenario,
    database: ConfigurationDatabase | None = None,
    options: HybridOptions | None = None,
    *,
    mode: str = "paper",
) -> tuple[dict, PlanResult]:
    """Plan and execute ``scenario`` in ``mode`` (paper | adaptive); returns the summary
    metrics and the full result."""
    run = execute_scenario(scenario, database, options, mode=mode)
    return run.summary, run.result


def execute_scenario(
    scenario: Scenario,
    database: ConfigurationDatabase | None = None,
    options: HybridOptions | None = None,
    *,
    mode: str = "paper",
) -> ScenarioRun:
    """:func:`run_scenario` keeping the checks' per-tick data (see :func:`run_series`)."""
    db = database or ensure_database(load_robot(scenario.robot))
    planner = planner_for(scenario, db, replace(options or HybridOptions(), mode=mode))
    if scenario.start_q is not None:
        q0 = np.array(scenario.start_q, dtype=float)
    else:
        q0 = planner.start_configuration(np.array(scenario.start_position), scenario.obstacles_at(0.0))
    result = planner.plan(
        q0,
        np.array(scenario.goal),
        scenario.obstacles_at,
        dt=scenario.dt,
        max_duration_s=scenario.max_duration_s,
    )
    check = verify_trajectory(
        planner.robot, result.times, result.q, scenario.obstacles_at, scenario.safety_distance
    )
    params = replace(params_from_robot(planner.robot), min_distance_m=scenario.safety_distance)
    sep = separation_check(planner.robot, result.times, result.q, scenario.obstacles_at, params)
    goal_t = next((e.t for e in result.events if e.kind == "goal_reached"), None)
    med = lambda a: float(np.median(a)) if len(a) else None  # noqa: E731
    summary = {
        "scenario": scenario.name,
        "mode": mode,
        "reached_goal": result.reached_goal,
        "final_state": result.final_state,
        "collisions": check.collisions,
        "safety_violations": check.safety_violations,
        "min_clearance_m": check.min_clearance_m,
        "reconfigurations": result.count("reconfigure"),
        "replans": result.count("replan"),
        "fallbacks": result.count("fallback"),
        "holds": result.count("hold"),
        "steps": len(result.tracking_error),
        "ticks": len(result.times) - 1,
        "time_to_goal_s": goal_t,
        "max_tracking_error_m": float(np.max(result.tracking_error)) if len(result.tracking_error) else None,
        "final_error_m": float(np.linalg.norm(result.tool[-1] - np.array(scenario.goal))),
        "astar_ms_median": med(result.astar_ms),
        "omrm_ms_median": med(result.omrm_ms),
        "verified_samples": check.samples,
        "separation_violations": sep.violations,
        "min_separation_m": sep.min_separation_m,
        "min_required_separation_m": sep.min_required_separation_m,
        "min_separation_margin_m": sep.min_margin_m,
        "slowed_ticks": result.slowed_ticks,
        "reconfigurations_avoided": result.reconfigurations_avoided,
        "returns": result.count("return"),
        "returns_deferred": result.returns_deferred,
    }
    return ScenarioRun(summary, result, check, sep)


def _finite(a: np.ndarray) -> list:
    """``a`` as nested lists, NaN and inf as None (JSON has no non-finite numbers)."""
    return [_finite(x) if np.ndim(x) else (float(x) if math.isfinite(x) else None) for x in a]


def run_series(run: ScenarioRun, safety_distance: float) -> dict:
    """The run tick by tick, JSON-ready; every array has one row per tick (T of them).

    Keys: ``t`` (T,) [s]; ``q`` (T, 6) [rad]; ``tool`` (T, 3) [m] the tool point in the base
    frame; ``min_clearance_m`` (T,) [m] the FCL check's smallest body-obstacle distance over
    the tick (None: no obstacle); ``people``: per person id, ``required_separation_m`` (S_p)
    and ``separation_m`` (T,) [m] (None where the arm did not move or the person was absent);
    ``safety_distance_m`` [m]; ``events``: ``{t [s], kind, detail}`` in order.
    """
    r = run.result
    return {
        "t": _finite(r.times),
        "q": _finite(r.q),
        "tool": _finite(r.tool),
        "min_clearance_m": _finite(run.check.tick_clearance_m),
        "people": {
            pid: {"required_separation_m": _finite(v["required"]), "separation_m": _finite(v["separation"])}
            for pid, v in run.separation.people.items()
        },
        "safety_distance_m": float(safety_distance),
        "events": [{"t": float(e.t), "kind": e.kind, "detail": e.detail} for e in r.events],
    }


def _table(rows: list[tuple[str, object]]) -> str:
    width = max(len(k) for k, _ in rows)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    return "\n".join(f"{k:<{width}}  {fmt(v)}" for k, v in rows)


def run_cli(name: str, mode: str = "paper", json_path: str | None = None) -> dict:
    """``hybrid-planner scenario run NAME|FILE``: a summary table on stdout, JSON optionally.

    Returns what the JSON holds: the summary (per mode for ``both``), each mode's with its
    :func:`run_series` under ``series``.
    """
    scenario = load_scenario(name)
    modes = ("paper", "adaptive") if mode == "both" else (mode,)
    executed = {m: execute_scenario(scenario, mode=m) for m in modes}
    runs = {m: run.summary for m, run in executed.items()}
    if len(modes) == 1:
        summary = dict(runs[modes[0]])
        print(_table(list(summary.items())))
    else:
        keys = [k for k in runs["paper"] if k not in ("scenario", "mode")]
        width = max(len(k) for k in keys)
        fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
        print(f"{'':<{width}}  {'paper':>12}  {'adaptive':>12}")
        for k in keys:
            print(f"{k:<{width}}  {fmt(runs['paper'][k]):>12}  {fmt(runs['adaptive'][k]):>12}")
        summary = {
            "scenario": scenario.name,
            "paper": dict(runs["paper"]),
            "adaptive": dict(runs["adaptive"]),
            "reached_goal": all(r["reached_goal"] for r in runs.values()),
            "collisions": sum(r["collisions"] for r in runs.values()),
        }
    for m, run in executed.items():
        target = summary if len(modes) == 1 else summary[m]
        target["series"] = run_series(run, scenario.safety_distance)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(summary, indent=2) + "\n")
    return summary
