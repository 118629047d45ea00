"""``hybrid-planner bench scenarios``: every shipped scenario in paper and adaptive mode.

For each scenario and mode: goal reached, contacts and safety-distance violations (the
independent FCL pass), ISO/TS 15066 separation violations, reconfigurations, re-plans,
fallbacks, holds, time to goal, and the planner's A*/OMRM medians. The markdown table is the
README's paper-vs-adaptive comparison; ``targets`` checks issue 8's targets on the hovering and
passing scenarios (adaptive reconfigurations <= 0.7 x paper's, time to goal <= 1.2 x paper's).
"""

from __future__ import annotations

import time
from pathlib import Path

from planner.database import ensure_database
from planner.scenarios import load_scenario, scenario_names
from planner.scenarios.runner import ScenarioRun, execute_scenario, run_series

COLUMNS = (
    "reached_goal",
    "collisions",
    "safety_violations",
    "separation_violations",
    "min_separation_m",
    "reconfigurations",
    "reconfigurations_avoided",
    "returns",
    "replans",
    "fallbacks",
    "holds",
    "time_to_goal_s",
    "max_tracking_error_m",
    "astar_ms_median",
    "omrm_ms_median",
)


FIGURE_SCENARIO = "hover-near-path"
"""The scenario whose runs the markdown report shows as figures (a hand near the path: where the modes differ)."""

TARGET_SCENARIOS = ("hover-near-path", "walk-past")
"""The hovering and passing scenarios issue 8's reconfiguration and time targets are judged on."""


def targets(results: dict[str, dict[str, dict]]) -> dict[str, dict]:
    """Issue 8's targets per hovering/passing scenario: ratios adaptive / paper and verdicts."""
    out = {}
    for name in TARGET_SCENARIOS:
        if name not in results:
            continue
        p, a = results[name]["paper"], results[name]["adaptive"]
        reconf = a["reconfigurations"] / p["reconfigurations"] if p["reconfigurations"] else None
        pt, at = p["time_to_goal_s"], a["time_to_goal_s"]
        time_ratio = at / pt if pt and at else None
        out[name] = {
            "reconfigurations_ratio": reconf,
            "reconfigurations_met": reconf is not None and reconf <= 0.7,
            "time_ratio": time_ratio,
            "time_met": time_ratio is not None and time_ratio <= 1.2,
            "separation_violations": a["separation_violations"],
        }
    return out


def _fmt(v: object) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}"
    return "–" if v is None else str(v)


def table(results: dict[str, dict[str, dict]]) -> str:
    """The paper-vs-adaptive table, one row per scenario and mode."""
    head = "| scenario | mode | " + " | ".join(COLUMNS) + " |"
    rule = "|" + "---|" * (len(COLUMNS) + 2)
    rows = [
        f"| {name} | {mode} | " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |"
        for name, modes in results.items()
        for mode, r in modes.items()
    ]
    return "\n".join([head, rule, *rows]) + "\n"


def _figures(runs: dict[str, ScenarioRun], safety_distance: float, markdown: Path) -> str:
    """The figure of each run in ``runs`` next to ``markdown``, as markdown image links ("" without matplotlib)."""
    from benchmarks.plots import PlotUnavailable, plot_run, require_matplotlib

    try:
        require_matplotlib()
    except PlotUnavailable:
        return ""
    lines = []
    for mode, scenario_run in runs.items():
        path = markdown.with_name(f"{markdown.stem}-{FIGURE_SCENARIO}-{mode}.png")
        plot_run(run_series(scenario_run, safety_distance), f"{FIGURE_SCENARIO} — {mode} mode", path)
        lines.append(f"![{FIGURE_SCENARIO}, {mode} mode]({path.name})")
    return "\n" + "\n\n".join(lines) + "\n" if lines else ""


def run(quick: bool = False, markdown: str | None = None) -> dict:
    db = ensure_database("ur5e", progress=False)
    names = scenario_names()
    if quick:
        names = [n for n in names if n.startswith("paper-sim")][:2]
    results: dict[str, dict[str, dict]] = {}
    runs: dict[str, ScenarioRun] = {}
    t0 = time.perf_counter()
    for name in names:
        scenario = load_scenario(name)
        results[name] = {}
        for mode in ("paper", "adaptive"):
            run = execute_scenario(scenario, db, mode=mode)
            results[name][mode] = run.summary
            if name == FIGURE_SCENARIO:
                runs[mode] = run
    text = table(results)
    if markdown:
        figures = _figures(runs, load_scenario(FIGURE_SCENARIO).safety_distance, Path(markdown))
        Path(markdown).write_text(text + figures)
    totals = {
        mode: {
            "reconfigurations": sum(r[mode]["reconfigurations"] for r in results.values()),
            "collisions": sum(r[mode]["collisions"] for r in results.values()),
            "separation_violations": sum(r[mode]["separation_violations"] for r in results.values()),
            "reached_goal": sum(bool(r[mode]["reached_goal"]) for r in results.values()),
        }
        for mode in ("paper", "adaptive")
    }
    return {
        "suite": "scenarios",
        "metrics": {
            "totals": totals,
            "targets": targets(results),
            "scenarios": results,
            "wall_s": time.perf_counter() - t0,
        },
        "markdown": text,
    }
