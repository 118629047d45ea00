"""The shipped scenarios: schema, loader, and full runs checked by the independent FCL pass."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cli.main import main as cli_main
from planner.errors import ScenarioError
from planner.scenarios import Scenario, load_scenario, scenario_names
from planner.scenarios.runner import run_scenario

SHIPPED = scenario_names()


def test_the_papers_scenarios_ship():
    assert {f"paper-sim-{i}" for i in range(1, 6)} | {"experiment-a", "experiment-b"} <= set(SHIPPED)
    # Issue 8's hovering, reaching-in and passing scenarios.
    assert {"hover-near-path", "reach-in-withdraw", "walk-past"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_scenario_reaches_goal_without_collision(name, default_db):
    scenario = load_scenario(name)
    summary, result = run_scenario(scenario, default_db)
    assert summary["reached_goal"], [e.detail for e in result.events if e.kind in ("hold", "failed")][:3]
    assert summary["collisions"] == 0
    assert summary["final_error_m"] <= default_db.header.cell_m
    assert summary["reconfigurations"] >= scenario.expect.min_reconfigurations
    assert summary["replans"] >= scenario.expect.min_replans
    # The arm never moves faster than the planner's joint speed bound.
    dq = np.abs(np.diff(result.q, axis=0)).max()
    assert dq <= 1.0 * scenario.dt + 1e-9


def test_experiment_b_replans_and_reconfigures(default_db):
    summary, result = run_scenario(load_scenario("experiment-b"), default_db)
    assert any(e.kind == "replan" and "blocks" in e.detail for e in result.events)
    assert summary["reconfigurations"] >= 4


def _minimal(**overrides):
    data = {"name": "t", "start_position": [0.4, 0.0, 0.3], "goal": [0.4, 0.3, 0.3]}
    data.update(overrides)
    return data


def test_keyframes_interpolate_with_velocity():
    sc = Scenario.model_validate(
        _minimal(
            obstacles=[
                {
                    "id": "p",
                    "kind": "sphere",
                    "radius": 0.05,
                    "appear_s": 0.5,
                    "vanish_s": 3.0,
                    "keyframes": [{"t": 1.0, "position": [0, 0, 0]}, {"t": 2.0, "position": [1, 0, 0]}],
                }
            ]
        )
    )
    assert sc.obstacles_at(0.2) == []
    (rest,) = sc.obstacles_at(0.7)
    np.testing.assert_allclose(rest.position, [0, 0, 0])
    np.testing.assert_allclose(rest.velocity, 0)
    (mid,) = sc.obstacles_at(1.25)
    np.testing.assert_allclose(mid.position, [0.25, 0, 0])
    np.testing.assert_allclose(mid.velocity, [1, 0, 0])
    assert sc.obstacles_at(3.0) == []


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"goal": [0.4, float("nan"), 0.3]}, "goal"),
        ({"start_q": [0.0] * 6}, "exactly one"),
        ({"obstacles": [{"id": "b", "kind": "box", "keyframes": [{"t": 0, "position": [0, 0, 0]}]}]}, "size"),
        (
            {"obstacles": [{"id": "b", "kind": "cone", "keyframes": [{"t": 0, "position": [0, 0, 0]}]}]},
            "kind",
        ),
        (
            {
                "obstacles": [
                    {
                        "id": "s",
                        "kind": "sphere",
                        "radius": 0.1,
                        "keyframes": [{"t": 1, "position": [0, 0, 0]}, {"t": 1, "position": [1, 0, 0]}],
                    }
                ]
            },
            "increase",
        ),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_scenario_files_say_what_is_wrong(tmp_path, overrides, words):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_minimal(**overrides)))
    with pytest.raises(ScenarioError, match=words):
        load_scenario(path)


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="paper-sim-1"):
        load_scenario("no-such-scenario")


def test_unreadable_yaml_is_reported(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(path)


def test_cli_lists_and_runs_a_scenario(tmp_path, capsys, default_db):
    assert cli_main(["scenario", "list"]) == 0
    assert "experiment-b" in capsys.readouterr().out
    out = tmp_path / "run.json"
    assert cli_main(["scenario", "run", "paper-sim-2", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in (
        "reached_goal",
        "collisions",
        "min_clearance_m",
        "reconfigurations",
        "replans",
        "fallbacks",
        "steps",
        "max_tracking_error_m",
        "astar_ms_median",
        "omrm_ms_median",
    ):
        assert key in data
    assert data["reached_goal"] is True and data["collisions"] == 0
    series = data["series"]  # one mode: the series sits beside the summary
    assert len(series["t"]) == len(series["q"]) == len(series["min_clearance_m"]) == data["ticks"] + 1


def test_cli_list_prints_every_description_whole(capsys):
    """``scenario list`` wraps the descriptions (lines of at most 100 characters) instead of
    cutting them: every word of every description appears, in order."""
    from planner.scenarios import load_shipped_scenario

    assert cli_main(["scenario", "list"]) == 0
    out = capsys.readouterr().out
    assert max(len(line) for line in out.splitlines()) <= 100
    flat = " ".join(out.split())
    for name in SHIPPED:
        description = " ".join(load_shipped_scenario(name).description.split())
        assert f"{name} {description}" in flat, name


PAPER_SIMS = [f"paper-sim-{i}" for i in range(1, 6)]


@pytest.mark.parametrize("name", SHIPPED)
def test_adaptive_mode_keeps_the_protective_distance(name, default_db):
    """Adaptive mode, every shipped scenario: no contact, and no moving tick closer than S_p
    to a person (or than the safety distance to an object), by the independent check."""
    summary, _ = run_scenario(load_scenario(name), default_db, mode="adaptive")
    assert summary["reached_goal"]
    assert summary["collisions"] == 0
    assert summary["separation_violations"] == 0


def test_adaptive_mode_reconfigures_less_on_the_paper_set_up(default_db):
    paper = sum(
        run_scenario(load_scenario(n), default_db, mode="paper")[0]["reconfigurations"] for n in PAPER_SIMS
    )
    adaptive = sum(
        run_scenario(load_scenario(n), default_db, mode="adaptive")[0]["reconfigurations"] for n in PAPER_SIMS
    )
    assert adaptive <= 0.7 * paper, (paper, adaptive)


@pytest.mark.parametrize("name", ["hover-near-path", "reach-in-withdraw"])
def test_the_planners_directed_speed_bounds_the_executed_one(name, default_db):
    """Cross-check of two independent computations: the directed speed towards each person
    that the scenario check measures from the executed trajectory (finite differences of
    points on the URDF cylinders, directions from Obstacle.distance) never exceeds the bound
    the planner kept it under (separation.directed_speeds at the tick's start), beyond the
    second-order difference between a tick's mean velocity and its initial one."""
    from planner import kinematics as K
    from planner.safety.separation import directed_speeds, params_from_robot
    from planner.scenarios import verify as V

    scenario = load_scenario(name)
    _, result = run_scenario(scenario, default_db, mode="adaptive")
    robot = default_db.robot
    near = params_from_robot(robot).constant_m
    cylinders = V._urdf_cylinders(robot)
    frames = K.link_frames(robot, result.q)
    checked = 0
    for i in range(1, len(result.times)):
        dt = result.times[i] - result.times[i - 1]
        people = [o for o in scenario.obstacles_at(float(result.times[i])) if o.role == "person"]
        if np.array_equal(result.q[i], result.q[i - 1]) or not people:
            continue
        start = V._axis_points(cylinders, frames[i - 1], 0.005)
        mean = (V._axis_points(cylinders, frames[i], 0.005) - start) / dt  # over the tick
        dq = (result.q[i] - result.q[i - 1]) / dt
        h = 1e-6
        nudged = K.link_frames(robot, (result.q[i - 1] + h * dq)[None])[0]
        now = (V._axis_points(cylinders, nudged, 0.005) - start) / h  # at the tick's start
        bound = directed_speeds(robot, result.q[i - 1], dq, people, min_gap_m=near)
        second_order = 0.5 * dt * np.abs(dq).sum() ** 2 * 1.0  # [m/s], 1 m: any point's lever arm
        for person, v_bound in zip(people, bound, strict=True):
            u, dist = V._towards(person, start)
            if dist.min() < near:
                continue  # the check uses the fastest point's speed there, the planner robot_speed
            towards = [max(0.0, float(np.max(np.einsum("pi,pi->p", v, u)))) for v in (now, mean)]
            assert towards[0] <= v_bound + 1e-5, (i, towards, v_bound)
            assert towards[1] <= v_bound + second_order, (i, towards, v_bound)
            checked += 1
    assert checked >= 100
