"""The shipped scenarios (``planner/scenarios/*.yaml``): their names, descriptions and loading."""

from __future__ import annotations

from pathlib import Path

from planner.errors import ScenarioError
from planner.scenarios.schema import Scenario, load_scenario_file

SCENARIO_DIR = Path(__file__).resolve().parent


def scenario_names() -> list[str]:
    """Names of the shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def list_scenarios() -> list[tuple[str, str]]:
    """(name, one-line description) of every shipped scenario."""
    out = []
    for name in scenario_names():
        sc = load_scenario(name)
        out.append((name, sc.description.strip().splitlines()[0] if sc.description.strip() else ""))
    return out


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name, or a scenario file by path.

    Raises:
        ScenarioError: unknown name (the message lists the shipped ones) or an invalid file.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json") or p.exists():
        return load_scenario_file(p)
    shipped = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not shipped.is_file():
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; shipped: {', '.join(scenario_names())}")
    return load_scenario_file(shipped)
