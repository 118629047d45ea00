"""Shipped scenarios (``planner/scenarios/*.yaml``), their loader, and running one.

Modules: :mod:`~planner.scenarios.schema` (the file format), :mod:`~planner.scenarios.catalog`
(the shipped scenarios), :mod:`~planner.scenarios.verify` (independent checks of a run),
:mod:`~planner.scenarios.runner` (a scenario through the hybrid planner; imported on its own, since
it loads the planner and the independent checks).
"""

from __future__ import annotations

from planner.scenarios.catalog import (
    MAX_SCENARIO_BYTES,
    SCENARIO_DIR,
    list_scenarios,
    load_scenario,
    load_shipped_scenario,
    scenario_names,
)
from planner.scenarios.schema import Keyframe, Scenario, ScenarioObstacle, load_scenario_file

__all__ = [
    "MAX_SCENARIO_BYTES",
    "SCENARIO_DIR",
    "Keyframe",
    "Scenario",
    "ScenarioObstacle",
    "list_scenarios",
    "load_scenario",
    "load_scenario_file",
    "load_shipped_scenario",
    "scenario_names",
]
