"""``hybrid-planner scenario run --plot/--json``: the per-tick series and the figures (benchmarks/plots.py)."""

from __future__ import annotations

import json
import struct
import sys

import numpy as np
import pytest

from cli.main import main as cli_main
from planner import kinematics as K
from planner.scenarios import load_scenario

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path) -> tuple[int, int]:
    """(width, height) [px] from a PNG's IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def _values(column: list) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in column], dtype=float)


def _check_series(run: dict, robot, goal: np.ndarray) -> None:
    """The series of one mode: every column one row per tick, and its values agree with the
    summary numbers computed from the same checks."""
    s = run["series"]
    t = np.array(s["t"])
    n = len(t)
    assert n == run["ticks"] + 1
    assert np.all(np.diff(t) > 0)
    q = np.array(s["q"])
    assert q.shape == (n, 6)
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    tool = np.array(s["tool"])
    assert tool.shape == (n, 3)
    assert np.linalg.norm(tool[-1] - goal) == pytest.approx(run["final_error_m"], abs=1e-12)
    # The tool column is the tool point of the q column (the one FK home).
    np.testing.assert_allclose(K.tool_position(robot, q), tool, atol=1e-9)
    clearance = _values(s["min_clearance_m"])
    assert clearance.shape == (n,) and np.all(np.isfinite(clearance))  # the hand is there throughout
    assert np.all(clearance >= 0.0)
    assert clearance.min() == pytest.approx(run["min_clearance_m"], abs=1e-12)
    assert s["safety_distance_m"] > 0
    assert set(s["people"]) == {"hand"}
    required = _values(s["people"]["hand"]["required_separation_m"])
    separation = _values(s["people"]["hand"]["separation_m"])
    assert required.shape == separation.shape == (n,)
    moved = ~np.isnan(separation)
    assert np.array_equal(moved, ~np.isnan(required)) and not moved[0]
    assert np.all(required[moved] >= s["safety_distance_m"] - 1e-12)
    assert np.nanmin(separation) == pytest.approx(run["min_separation_m"], abs=1e-12)
    assert int(np.sum(separation[moved] < required[moved])) == run["separation_violations"]
    events = s["events"]
    assert events and events[-1]["kind"] == "goal_reached"
    assert all(t[0] <= e["t"] <= t[-1] and e["detail"] for e in events)
    assert sum(e["kind"] == "reconfigure" for e in events) == run["reconfigurations"]


def test_scenario_run_plots_and_writes_the_series(tmp_path, capsys, default_db):
    """Both modes of a shipped scenario with a person: one readable PNG per mode, and a JSON
    series whose columns agree in length with the ticks and in value with the summary."""
    plot, out = tmp_path / "figs" / "hover.png", tmp_path / "hover.json"
    argv = ["scenario", "run", "hover-near-path", "--mode", "both", "--json", str(out), "--plot", str(plot)]
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    for mode in ("paper", "adaptive"):
        png = tmp_path / "figs" / f"hover-{mode}.png"
        assert str(png) in printed
        width, height = _png_size(png)
        assert 800 <= width <= 2400 and 800 <= height <= 2400
        assert 30_000 < png.stat().st_size < 3_000_000  # drawn, not blank
    assert not plot.exists()
    data = json.loads(out.read_text())
    goal = np.array(load_scenario("hover-near-path").goal)
    for mode in ("paper", "adaptive"):
        _check_series(data[mode], default_db.robot, goal)
    assert "series" not in printed  # the table stays a table


def test_plot_without_matplotlib_says_how_to_install(tmp_path, capsys, monkeypatch):
    """Where matplotlib cannot be imported, --plot fails at once with exit 2 and the install
    command; no figure and no JSON are written."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes ``import matplotlib`` fail
    plot, out = tmp_path / "run.png", tmp_path / "run.json"
    argv = ["scenario", "run", "paper-sim-1", "--json", str(out), "--plot", str(plot)]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert "matplotlib" in err and "pip install 'hybrid-planner[plot]'" in err
    assert not plot.exists() and not out.exists()


def test_plot_of_a_series_without_people_or_events(tmp_path):
    """A run with no person and no event still draws (empty columns are left out, not errors)."""
    from benchmarks.plots import plot_run

    n = 5
    series = {
        "t": [0.1 * i for i in range(n)],
        "q": [[0.0] * 6 for _ in range(n)],
        "tool": [[0.4, 0.01 * i, 0.3] for i in range(n)],
        "min_clearance_m": [None] * n,
        "people": {},
        "safety_distance_m": 0.02,
        "events": [],
    }
    path = plot_run(series, "empty world", tmp_path / "empty.png")
    assert _png_size(path)[0] > 0


@pytest.mark.parametrize("name", ["run.pdf", "run", ".png"])
def test_plot_wants_a_png_file_name(tmp_path, capsys, name):
    """--plot refuses a name that is not FILE.png before anything runs (argparse: exit 2)."""
    with pytest.raises(SystemExit) as exc:
        cli_main(["scenario", "run", "paper-sim-1", "--plot", str(tmp_path / name)])
    assert exc.value.code == 2
    assert "ending in .png" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_one_mode_writes_the_named_png_and_a_series_beside_the_summary(tmp_path, capsys, default_db):
    """One mode, a scenario with a box only: the figure is FILE.png itself, the series has no
    people, and its clearance column gives the summary's minimum."""
    plot, out = tmp_path / "sim1.png", tmp_path / "sim1.json"
    assert cli_main(["scenario", "run", "paper-sim-1", "--json", str(out), "--plot", str(plot)]) == 0
    assert _png_size(plot)[0] >= 800
    assert [p.name for p in tmp_path.glob("*.png")] == ["sim1.png"]
    data = json.loads(out.read_text())
    series = data["series"]
    assert series["people"] == {}
    clearance = _values(series["min_clearance_m"])
    assert len(clearance) == data["ticks"] + 1
    assert clearance.min() == pytest.approx(data["min_clearance_m"], abs=1e-12)


def test_the_bench_markdown_embeds_a_figure_per_mode(tmp_path, default_db):
    from benchmarks.scenarios import FIGURE_SCENARIO, _figures
    from planner.scenarios.runner import execute_scenario

    scenario = load_scenario("paper-sim-1")
    runs = {mode: execute_scenario(scenario, default_db, mode=mode) for mode in ("paper", "adaptive")}
    text = _figures(runs, scenario.safety_distance, tmp_path / "RESULTS.md")
    for mode in ("paper", "adaptive"):
        name = f"RESULTS-{FIGURE_SCENARIO}-{mode}.png"
        assert f"]({name})" in text
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _figures({}, 0.02, tmp_path / "RESULTS.md") == ""
