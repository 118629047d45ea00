"""The shipped scenarios (``planner/scenarios/*.yaml``): their names, descriptions and loading.

Two loaders: :func:`load_shipped_scenario` takes a name only, checked against
:func:`scenario_names` before any file is opened, and reads at most :data:`MAX_SCENARIO_BYTES`
of a regular file (what the service uses for anything a request names);
:func:`load_scenario` also reads a scenario file by path (the command line's
``hybrid-planner scenario run FILE``).
"""

from __future__ import annotations

import stat
from pathlib import Path

from planner.errors import ScenarioError, UnknownScenario
from planner.scenarios.schema import Scenario, load_scenario_file

SCENARIO_DIR = Path(__file__).resolve().parent
MAX_SCENARIO_BYTES = 64 << 10  # largest shipped scenario file read [bytes]
_ECHO_CHARS = 64  # an unknown name is quoted in the error up to this many characters


def scenario_names() -> list[str]:
    """Names of the shipped scenarios, sorted (file stems: no separators, no suffix)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def list_scenarios() -> list[tuple[str, str]]:
    """(name, one-line description) of every shipped scenario."""
    out = []
    for name in scenario_names():
        sc = load_shipped_scenario(name)
        out.append((name, sc.description.strip().splitlines()[0] if sc.description.strip() else ""))
    return out


def _unknown(name: object, names: list[str]) -> UnknownScenario:
    if isinstance(name, str):
        shown = repr(name if len(name) <= _ECHO_CHARS else name[:_ECHO_CHARS] + "…")
    else:
        shown = f"of type {type(name).__name__}"
    return UnknownScenario(
        f"unknown scenario {shown}: give the name of a shipped scenario (no path, no suffix), "
        f"one of: {', '.join(names)}"
    )


def load_shipped_scenario(name: str) -> Scenario:
    """The shipped scenario called ``name`` (one of :func:`scenario_names`, exactly).

    Nothing is opened unless ``name`` is in the list; the file read must be a regular file of at
    most :data:`MAX_SCENARIO_BYTES`.

    Raises:
        UnknownScenario: ``name`` is not a shipped name (the message lists them).
        ScenarioError: the shipped file is not a regular file, is over the size bound or is invalid.
    """
    names = scenario_names()
    if not isinstance(name, str) or name not in names:
        raise _unknown(name, names)
    path = SCENARIO_DIR / f"{name}.yaml"
    try:
        st = path.stat()
    except OSError as exc:
        raise ScenarioError(f"shipped scenario {name!r} cannot be read: {exc.strerror}") from exc
    if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"shipped scenario {name!r} is not a regular file of at most {MAX_SCENARIO_BYTES} bytes"
        )
    return load_scenario_file(path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name, or a scenario file by path (command line only: it opens any path).

    Raises:
        UnknownScenario: neither a file nor a shipped name (the message lists the shipped ones).
        ScenarioError: an invalid file.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json") or p.exists():
        return load_scenario_file(p)
    return load_shipped_scenario(str(name_or_path))
